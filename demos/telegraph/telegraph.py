"""Telegraph demo: shear waves in shaken glass beads.

Granular Solid Hydrodynamics says that the jiggling of the grains, the granular
temperature T_g, both softens a granular medium and lets its elastic strain relax.
A shear wave then obeys a telegraph equation (Jiang & Liu, eq. ew4):

    (d_t^2 + lambda T_g d_t) u = c^2 d_x^2 u,   c = (1 - alpha(T_g)) c_qs,

so that c^2 q^2 = omega^2 + i omega lambda T_g: waves propagate and decay at the rate
lambda T_g/2 when omega >> lambda T_g, and diffuse when omega << lambda T_g.

This demo does not solve that equation. It solves the GSH equations themselves
(momentum with the stress derived from the elastic energy, and the relaxation of the
elastic strain) for glass beads prestressed to 50 kPa and held at an ambient T_a,
measures the complex frequencies of standing shear modes, and checks them against
the roots of the dispersion relation. Then it sends a pulse down a longer column and
measures its speed and decay length 2c/(lambda T_a).

    mpirun -n 2 python3 demos/telegraph/telegraph.py [--study] [--out DIR] [--set name=value ...]
"""

import argparse
import math

from gsh_dolfinx import Parameters, theory
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.runner import rank0_print as say
from gsh_dolfinx.runner import run_scene
from gsh_dolfinx.scenes.telegraph import Options

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--study", action="store_true", help="full work-precision study (a few minutes)")
ap.add_argument("--out", default="results/telegraph", help="output directory")
ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="scene option or parameter")
args = ap.parse_args()
settings = dict(s.split("=", 1) for s in args.set)
if args.study:
    settings["study"] = "true"
quiet_jit()

# The medium: glass beads at their reference density, compressed isotropically.
p, opts = Parameters(), Options()
rho = p.rho_ref
Delta0 = theory.isotropic_compression(opts.pressure, rho, p)
c_qs = theory.quasi_static_shear_speed(Delta0, rho, p)
say(f"glass beads, rho = {rho:.0f} kg/m^3, prestress {opts.pressure / 1e3:.0f} kPa "
    f"(Delta0 = {Delta0:.3e}): quasi-static shear speed c_qs = {c_qs:.1f} m/s")

# What the theory expects: lambda T_a against c q decides between waves and diffusion.
for T_a in opts.list("temperatures"):
    c = theory.telegraph_speed(Delta0, T_a, rho, p)
    say(f"  T_a = {T_a:7.1e}: c = {c:6.1f} m/s, damping lambda T_a/2 = "
        f"{theory.lam(rho, p) * T_a / 2:9.3g} 1/s, c q for q = pi/L: {c * math.pi / opts.length:7.1f} 1/s")

# Run GSH and measure: the scene prints the comparison table as it goes.
summary = run_scene("telegraph", settings, args.out)

# The verdict.
say(f"\nmax relative error of omega over {len(summary['modes'])} roots: {summary['max_rel_error']:.2e} "
    f"({'within' if summary['max_rel_error'] <= 1e-4 else 'ABOVE'} the target 1e-4)")
if "pulse" in summary:
    pulse = summary["pulse"]
    say(f"pulse: speed {pulse['speed_measured']:.2f} m/s against c = {pulse['speed_theory']:.2f} m/s, "
        f"decay length {pulse['decay_length_measured']:.3f} m against 2c/(lambda T_a) = "
        f"{pulse['decay_length_theory']:.3f} m")
say(f"figures: {args.out}/dispersion.png, self_heating.png, work_precision.png; fields: {args.out}/*.xdmf "
    f"(ParaView); numbers: {args.out}/summary.json")
