"""Serial LU package: PETSc's own LU against MUMPS (the default) on the 1D telegraph run.

The same standing-mode run of the telegraph scene is timed with each package, alternating
twice; the fastest time per step of each is kept. The package is chosen through PETSc's
database (gsh_pc_factor_mat_solver_type), which NonlinearSolver leaves to the caller.
"""

from __future__ import annotations

import dataclasses

from petsc4py import PETSc

import common  # noqa: F401  (paths, quiet JIT)
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import telegraph

PACKAGES = ("mumps", "petsc")


def figure(cells: int = 48, repetitions: int = 2) -> dict:
    """Time per step of the telegraph standing-mode run with each LU package."""
    p = Parameters()
    o = dataclasses.replace(telegraph.Options(), temperatures="1e-3", modes="1,2,3", cells=cells,
                            steps_per_period=200.0, periods=2.0, pulse=False)
    telegraph.measure_modes(dataclasses.replace(o, steps_per_period=10.0, periods=0.5), p,
                            log=lambda *a: None)                # JIT outside the timing
    opts = PETSc.Options()
    per_step = {k: [] for k in PACKAGES}
    errors = {}
    try:
        for _ in range(repetitions):
            for package in PACKAGES:
                opts["gsh_pc_factor_mat_solver_type"] = package
                (r, *_) = telegraph.measure_modes(o, p, log=lambda *a: None)
                per_step[package].append(r["wall_time_s"] / r["steps"])
                errors[package] = r["rel_error"]
    finally:
        opts.delValue("gsh_pc_factor_mat_solver_type")
    best = {k: min(v) for k, v in per_step.items()}
    return dict(cells=cells, per_step_s=best, all_per_step_s=per_step, rel_error=errors,
                speedup=best["mumps"] / best["petsc"])


if __name__ == "__main__":
    import json
    print(json.dumps(figure()))
