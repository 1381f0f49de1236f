"""Time steps of the 2D linear GSH scene at one size, with one solver; prints one JSON line.

    python benchmarks/step.py --dofs 1e5 --solver lu --steps 12 [--plain]
    mpirun -n 2 python benchmarks/step.py --dofs 2.5e5 --solver lu

Reports the wall time of the first step (Jacobian assembly, factorisation or preconditioner
setup, solve) and of the later steps (the factorisation or preconditioner is reused), Krylov
iterations per step and the peak memory summed over ranks. With --plain it also times plain
linear elastodynamics (velocity-stress form) on the same mesh and space with the same solver,
interleaved step by step with the GSH steps so that both see the same machine load.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from mpi4py import MPI

import common as c

SOLVERS = {"lu": c.LU, "fieldsplit": c.FIELDSPLIT}


def later(times: list[float], skip: int = 3) -> float:
    """Median wall time of the steps after the first `skip` (BDF2 start-up, caches)."""
    return float(np.median(times[skip:]))


def measure(dofs: float, solver: str, steps: int, plain: bool, degree: int = 2,
            extra: dict | None = None) -> dict:
    """Build the scene, step it, and return the timings."""
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    mesh, facets, h = c.mesh_2d(dofs, degree)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = c.gsh_model_2d(mesh, facets, degree)
    c.global_options(dict(SOLVERS[solver], **(extra or {})))
    stepper = c.gsh_stepper(model, {})
    if solver == "fieldsplit":
        c.use_fieldsplit(stepper.solver, model)
    t_setup = time.perf_counter() - t0
    dt = c.stable_dt(h)
    n = c.dofs_of(model.W)
    twin = c.PlainElastodynamics(model, dt, {}) if plain else None
    if twin is not None and solver == "fieldsplit":
        c.use_fieldsplit(twin.solver, model)

    gsh_times, plain_times, ksp = [], [], []
    last = [0.0, 0]

    def on_step(t: float, step: int) -> None:
        """Close the GSH step's clock, then run one twin step (interleaved: same machine load)."""
        gsh_times.append(time.perf_counter() - last[0])
        ksp.append(stepper.stats.ksp_its - last[1])
        if twin is not None:
            t1 = time.perf_counter()
            twin.step()
            plain_times.append(time.perf_counter() - t1)
        last[0], last[1] = time.perf_counter(), stepper.stats.ksp_its
    comm.barrier()
    last[0] = time.perf_counter()
    stepper.run(steps * dt * (1 + 1e-13), dt, on_step=on_step)   # exactly `steps` steps of dt
    finite = comm.allreduce(bool(np.isfinite(model.w.x.array).all()), op=MPI.LAND)
    if not finite:
        raise RuntimeError("the 2D scene's state is no longer finite: the timings would be of NaNs")
    gsh_times = _slowest(gsh_times, comm)
    plain_times = _slowest(plain_times, comm)
    out = dict(dofs=n, ranks=comm.size, solver=solver, degree=degree, h=h, dt=dt, steps=steps,
               mesh_s=t_mesh, setup_s=t_setup, first_s=gsh_times[0], later_s=later(gsh_times),
               step_times_s=gsh_times, ksp_its_per_step=ksp,
               peak_rss_mb=comm.allreduce(c.peak_rss_mb(), op=MPI.SUM))
    if twin is not None:
        out.update(plain_first_s=plain_times[0], plain_later_s=later(plain_times), plain_step_times_s=plain_times)
    return out


def _slowest(times: list[float], comm) -> list[float]:
    """Per-step times, the slowest rank's."""
    local = np.array(times, dtype=float)
    out = np.empty_like(local)
    comm.Allreduce(local, out, op=MPI.MAX)
    return out.tolist()


def main() -> None:
    """Command line: one size, one solver."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=float, default=1e5)
    ap.add_argument("--solver", choices=list(SOLVERS), default="lu")
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--degree", type=int, default=2)
    ap.add_argument("--plain", action="store_true")
    ap.add_argument("--option", action="append", default=[], help="extra PETSc option key=value (gsh_ prefix)")
    a = ap.parse_args()
    res = measure(a.dofs, a.solver, a.steps, a.plain, a.degree, dict(o.split("=", 1) for o in a.option))
    if MPI.COMM_WORLD.rank == 0:
        print(json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
