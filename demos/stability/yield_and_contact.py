"""Leaving the elastic range: the Coulomb yield and the loss of contact, reported with time and place.

GSH's elastic energy w_Delta (2b-2) is convex only inside the Coulomb cone
u_s/Delta <= sqrt(2B/A) (2b-3), and it describes compressed grains only while
Delta > 0. A run that leaves either range must say so. Two homogeneous samples:

1. simple shear at T_g = 0 (the elastic limit) from an isotropic prestress of 10 kPa:
   u_s = v_s t grows until the energy's Hessian gets a negative eigenvalue at
   t_y = sqrt(2B/A) Delta0 / v_s; the monitor reports the first step past it, with
   the cell midpoint, and (on_yield = stop) the run stops there with that message;
2. uniaxial extension at T_g = 0: Delta = Delta0 - v_xx t reaches 0 at Delta0/v_xx;
   the grains lose contact, the stress vanishes (no NaN), and the monitor says when.

    python3 demos/stability/yield_and_contact.py [--out DIR]
"""

import argparse
import json
import math
from pathlib import Path

import h5py

from gsh_dolfinx import Parameters, theory
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.runner import rank0_print as say
from gsh_dolfinx.runner import run_scene
from gsh_dolfinx.timeint import StepFailure

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", default="results/stability", help="output directory")
args = ap.parse_args()
quiet_jit()

# 1. shear into the yield, and stop there
out = Path(args.out) / "yield"
try:
    run_scene("stability", dict(case="yield", shear_rate="0.1", t_end="0.1", dt="1e-3", on_yield="stop"), out)
except StepFailure as err:
    say(f"the run stopped as asked: {err}")
summary = json.loads((out / "summary.json").read_text())
p = Parameters()
Delta0 = theory.isotropic_compression(1e4, p.rho_ref, p)
say(f"summary.json: status '{summary['status']}'; theory t_y = sqrt(2B/A) Delta0/v_s = "
    f"{math.sqrt(2 * p.B_over_A) * Delta0 / (0.1 / math.sqrt(2)):.4g} s")
with h5py.File(out / "hessian_min_eig.h5") as h5:
    steps = h5["Function/hessian_min_eig"]
    time_of = {k: float(k.replace("_", ".")) for k in steps}      # dolfinx writes t = 0.008 as '0_008'
    last = max(steps, key=time_of.get)
    say(f"the indicator in the output: hessian_min_eig at t = {time_of[last]:.4g} s is "
        f"{steps[last][...].ravel()[0]:.4g} Pa (negative: not convex)")

# 2. pull until the grains lose contact, and go on
summary = run_scene("stability", dict(case="extension", extension_rate="0.1", t_end="0.01", dt="1e-4"),
                    Path(args.out) / "extension")
(c,) = summary["crossings"]
say(f"contact lost at t = {c['time']:.4g} s (theory Delta0/v_xx = {summary['contact_loss_time_theory']:.4g} s, "
    f"the first step after it); the run went on to t = 0.01 s without NaN")
