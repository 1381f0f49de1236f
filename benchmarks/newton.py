"""Newton on the hypoplastic shear element test: SNES iterations per step and the convergence order.

The iteration count is that of the shear scene itself (scenes/shear.py, default options: a
one-cell sample with u*_xy, Delta and T_g solved under a prescribed velocity gradient, loaded,
unloaded and settled to the critical state). Its strain steps are small, so Newton mostly
converges in one iteration; the convergence order is therefore shown on a hard start of the
same model (T_g at 1% of its steady value, 100x larger strain steps), with every residual
norm recorded by a SNES monitor.
Quadratic convergence shows as an observed order log(r_(k+1)/r_k) / log(r_k/r_(k-1)) near 2.
"""

from __future__ import annotations

import math

import numpy as np

import common  # noqa: F401  (paths, quiet JIT)
from gsh_dolfinx import elements as el
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import shear
from gsh_dolfinx.timeint import TimeStepper, scheme
from mpi4py import MPI


def observed_orders(norms: list[float], floor: float) -> list[float]:
    """log(r_(k+1)/r_k) / log(r_k/r_(k-1)) along one solve, while the norms are above round-off."""
    r = [x for x in norms if x > floor]
    return [math.log(r[k + 1] / r[k]) / math.log(r[k] / r[k - 1])
            for k in range(1, len(r) - 1) if r[k] < r[k - 1]]


def scene_iterations() -> dict:
    """SNES iterations per step of the shear scene with its default options (load, unload, settle)."""
    r = shear.shear_history(shear.Options(), Parameters(), None, log=lambda *a: None)
    its = r["series"]["snes_its"][1:]
    return dict(steps=r["steps"], mean_snes_its=float(its.mean()), max_snes_its=int(its.max()),
                histogram=np.bincount(its.astype(int)).tolist(), wall_time_s=r["wall_time_s"])


def convergence_demo(strain: float = 0.01, strain_step: float = 1e-3, T0_fraction: float = 0.01,
                     rate: float = 1.0, pressure: float = 5e4, integrator: str = "bdf2") -> dict:
    """A hard start (cold sample, 100x the scene's strain step): residual norms of every Newton solve."""
    p = Parameters()
    rho = p.rho_ref
    v_s = el.shear_rate(rate)
    T_ss = el.th.steady_temperature(v_s, 0.0, rho, p)
    model = el.homogeneous_model(MPI.COMM_WORLD, p, el.simple_shear(lambda t: rate), pressure,
                                 T0_fraction * T_ss, integrator=integrator)
    stepper = TimeStepper(model, scheme(integrator), progress=False)
    history: list[list[float]] = []

    def monitor(snes, its: int, norm: float) -> None:
        if its == 0:
            history.append([])
        history[-1].append(float(norm))
    stepper.solver.snes.setMonitor(monitor)
    dt = strain_step / v_s
    n = int(round(strain / strain_step))
    stepper.run(n * dt, dt)
    its = np.array(stepper.stats.snes_its_per_step, dtype=float)
    orders = []
    for norms in history:
        orders += observed_orders(norms, floor=1e-13 * max(norms[0], 1e-300))
    # the step with the most iterations shows the convergence best
    worst = max(history, key=len)
    return dict(steps=int(its.size), mean_snes_its=float(its.mean()), max_snes_its=int(its.max()),
                strain=strain, strain_step=strain_step, T0_fraction=T0_fraction, rate=rate,
                integrator=integrator,
                snes_rtol=1e-10, example_residuals=worst,
                observed_order_median=float(np.median(orders)) if orders else float("nan"),
                observed_orders_n=len(orders), rejected=stepper.stats.rejected)


if __name__ == "__main__":
    import json
    print(json.dumps(dict(scene=scene_iterations(), hard_start=convergence_demo())))
