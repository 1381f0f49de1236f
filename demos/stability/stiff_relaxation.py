"""Stiff relaxation: which integrator a user can trust when dt is a million times tau_T.

A sheared, shaken sample at rest cools: its granular temperature T_g falls in a time
tau_T = rho b/gamma1 ~ 1e-3 s (2c-4), and its shear strain relaxes at the rate
lambda T_g (2c-8). Loading, in contrast, takes seconds, so a useful time step is
1e3..1e6 tau_T. This story takes one step size dt = 1e3 tau_T and three integrators:

- backward Euler (the stability scene's default) is L-stable and monotone: T_g and
  u* fall without overshoot, for any dt;
- BDF2 is L-stable but not monotone: its history term pushes T_g below zero, which
  the SNES variable bound T_g >= 0 (vinewtonrsls, on by default) turns into T_g = 0,
  and then still carries u* across zero (the overshoot is shown);
- Crank-Nicolson is A- but not L-stable: on u' = -k u it rings with R -> -1, and on
  T_g's quadratic sink it has no real solution once dt > (1 + sqrt 2) tau_T/T_g:
  without the bound Newton fails, the step is halved 8 times and the run stops.

    python3 demos/stability/stiff_relaxation.py [--out DIR]
"""

import argparse
from pathlib import Path

from gsh_dolfinx import Parameters, theory
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.runner import rank0_print as say
from gsh_dolfinx.runner import run_scene
from gsh_dolfinx.timeint import StepFailure

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", default="results/stability", help="output directory")
args = ap.parse_args()
quiet_jit()

p = Parameters()
tau = theory.tau_T(p.rho_ref, p)
dt = 1e3 * tau
say(f"tau_T = {tau:.3e} s; every run below takes steps of dt = {dt:.3g} s = 1e3 tau_T, from T_g = 1")
say(f"{'integrator':>10} {'T_g bound':>9} {'T_g':>18} {'min T_g':>9} {'min u*/u0':>10} {'u* sign changes':>15}")
for integrator in ("be", "bdf2", "cn"):
    for bound in (True, False):
        out = Path(args.out) / f"{integrator}_{'bounded' if bound else 'free'}"
        settings = dict(integrator=integrator, dt=str(dt), t_end=str(10 * dt), bound_T=str(bound))
        try:
            s = run_scene("stability", settings, out, log=lambda *a: None)
            say(f"{integrator:>10} {str(bound):>9} {'monotone' if s['T_monotone'] else 'not monotone':>18} "
                f"{s['T_min']:9.3g} {s['u_min_over_u0']:10.3g} {s['u_sign_changes']:15d}")
        except StepFailure as err:
            say(f"{integrator:>10} {str(bound):>9}   run stopped: {err}")
say("\nonly backward Euler (the default) decays monotonically for every dt; see docs/stability.md")
