"""Time integration of M d_t y = F(y): backward Euler, Crank-Nicolson, variable-step BDF2.

Each step solves  M (c0 y + c1 y_n + c2 y_(n-1))/dt = b0 F(y) + b1 F(y_n).
Adaptive steps use the difference between the solution and an explicit
extrapolation of the history (order p) as an estimate of the local error; a step
whose estimate exceeds the tolerance, or whose Newton solve fails, is rejected and
retried with a smaller step, a bounded number of times.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from mpi4py import MPI

from .model import GSHModel
from .nonlinear import NonlinearSolver, SolveStats


@dataclass(frozen=True)
class Scheme:
    """A linear multistep or theta scheme, by its coefficients."""

    name: str
    order: int
    uses_old_flux: bool      # F(y_n) appears (theta < 1)
    uses_history: bool       # y_(n-1) appears (multistep)
    error_constant: float    # local error ~ error_constant * |y - y_predicted|
    l_stable: bool

    def coefficients(self, dt: float, dt_prev: float | None) -> tuple[tuple, tuple]:
        """(c0, c1, c2), (b0, b1) of this step; BDF2 starts with a backward Euler step."""
        if self.name == "cn":
            return (1.0, -1.0, 0.0), (0.5, 0.5)
        if self.name == "bdf2" and dt_prev is not None:
            r = dt / dt_prev
            return ((1 + 2 * r) / (1 + r), -(1 + r), r * r / (1 + r)), (1.0, 0.0)
        return (1.0, -1.0, 0.0), (1.0, 0.0)


SCHEMES = {
    "be": Scheme("be", 1, False, False, 1.0 / 3.0, True),
    "cn": Scheme("cn", 2, True, False, 1.0 / 11.0, False),
    "bdf2": Scheme("bdf2", 2, False, True, 2.0 / 7.0, True),
}


def scheme(name: str) -> Scheme:
    """Look up a scheme by name (be, cn, bdf2)."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"integrator '{name}' is unknown (allowed: {', '.join(SCHEMES)})") from None


class StepFailure(RuntimeError):
    """The run cannot continue: Newton failed after the allowed number of step reductions."""


class Interrupted(RuntimeError):
    """The run received SIGINT or SIGTERM and stopped after writing its state."""


@dataclass
class StepperStats:
    """Counts over a run, for summary.json."""

    steps: int = 0
    rejected: int = 0
    snes_its: int = 0
    ksp_its: int = 0
    snes_its_per_step: list = field(default_factory=list)


class _Signals:
    """Turns SIGINT/SIGTERM into a flag checked between steps on every rank."""

    def __init__(self) -> None:
        self.raised = 0
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handle)
            except ValueError:            # not in the main thread
                pass
        return self

    def _handle(self, signum, frame) -> None:
        self.raised = signum

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


class TimeStepper:
    """Advances a GSHModel in time with one scheme, fixed or adaptive steps."""

    def __init__(self, model: GSHModel, integrator: Scheme, solver_options: dict | None = None,
                 max_reductions: int = 8, progress: bool = True, print_fn: Callable = print):
        self.model, self.scheme = model, integrator
        self.solver = NonlinearSolver(model.residual, model.jacobian, model.w, model.bcs,
                                      model.is_linear, solver_options)
        self.max_reductions = max_reductions
        self.progress = progress
        self.print = print_fn
        self.comm = model.mesh.comm
        self.t = 0.0
        self.dt_prev: float | None = None
        self.stats = StepperStats()
        self._coeffs = None

    def reset(self, t: float = 0.0, dt_prev: float | None = None) -> None:
        """Restart the clock and counters (the model's state is left as it is)."""
        self.t, self.dt_prev = t, dt_prev
        self.stats = StepperStats()
        self._coeffs = None
        self.solver.invalidate_jacobian()

    # ----- one step -----
    def _prepare(self, dt: float) -> None:
        c, b = self.scheme.coefficients(dt, self.dt_prev)
        key = (dt, c, b)
        if key != self._coeffs:
            self.model.set_coefficients(dt, c, b)
            self.solver.invalidate_jacobian()
            self._coeffs = key
        self.model.set_time(self.t + dt, self.t)

    def try_step(self, dt: float) -> SolveStats:
        """Attempt one step of size dt from the accepted state; w holds the result if converged."""
        m = self.model
        self._prepare(dt)
        m.w.x.array[:] = m.w1.x.array       # initial guess: the previous state
        return self.solver.solve()

    def accept(self, dt: float, stats: SolveStats) -> None:
        """Make the current solution the new accepted state."""
        m = self.model
        m.w2.x.array[:] = m.w1.x.array
        m.w1.x.array[:] = m.w.x.array
        self.t += dt
        self.dt_prev = dt
        self.stats.steps += 1
        self.stats.snes_its += stats.snes_its
        self.stats.ksp_its += stats.ksp_its
        self.stats.snes_its_per_step.append(stats.snes_its)

    def error_estimate(self, dt: float, history: list[np.ndarray], times: list[float],
                       atol: float, rtol: float) -> float:
        """Scaled local-error estimate (<= 1 acceptable) from an extrapolation of order p."""
        p = self.scheme.order
        if len(history) < p + 1:
            return 0.0
        ts, ys = times[-(p + 1):], history[-(p + 1):]
        t_new = self.t + dt
        pred = np.zeros_like(ys[-1])
        for i, (ti, yi) in enumerate(zip(ts, ys)):       # Lagrange extrapolation to t_new
            li = np.prod([(t_new - tj) / (ti - tj) for j, tj in enumerate(ts) if j != i])
            pred += li * yi
        y = self.model.w.x.array
        n = self.model.W.dofmap.index_map.size_local * self.model.W.dofmap.index_map_bs
        diff = self.scheme.error_constant * (y[:n] - pred[:n])
        scale = atol + rtol * np.abs(y[:n])
        local = np.array([np.sum((diff / scale) ** 2), n], dtype=float)
        total = self.comm.allreduce(local, op=MPI.SUM)
        return float(np.sqrt(total[0] / max(total[1], 1.0)))

    # ----- a whole run -----
    def run(self, t_end: float, dt: float, on_step: Callable[[float, int], None] | None = None,
            adaptive: bool = False, atol: float = 1e-12, rtol: float = 1e-6,
            dt_min: float = 0.0, dt_max: float = np.inf, on_interrupt: Callable | None = None) -> None:
        """Advance to t_end; on_step(t, step) runs after every accepted step."""
        t_span = t_end - self.t
        eps = 1e-12 * max(abs(t_end), abs(t_span))
        history = [self.model.w1.x.array.copy()]
        times = [self.t]
        last_print = time.perf_counter()
        with _Signals() as sig:
            while self.t < t_end - eps:
                h = min(dt, t_end - self.t)
                for attempt in range(self.max_reductions + 1):
                    stats = self.try_step(h)
                    err = self.error_estimate(h, history, times, atol, rtol) if (
                        adaptive and stats.converged) else 0.0
                    if stats.converged and err <= 1.0:
                        break
                    self.stats.rejected += 1
                    h *= 0.5 if not stats.converged else max(0.2, 0.9 * err ** (-1.0 / (self.scheme.order + 1)))
                    if h < dt_min:
                        break
                else:
                    stats = None
                if stats is None or not stats.converged or (adaptive and err > 1.0):
                    self.model.w.x.array[:] = self.model.w1.x.array   # back to the last good state
                    raise StepFailure(
                        f"time step failed at t = {self.t:.6g} s: Newton did not converge "
                        f"(SNES reason {stats.reason if stats else 'n/a'}) after "
                        f"{self.max_reductions} step reductions down to dt = {h:.3g} s")
                self.accept(h, stats)
                history = (history + [self.model.w1.x.array.copy()])[-4:]
                times = (times + [self.t])[-4:]
                if adaptive:
                    grow = 2.0 if err == 0.0 else min(2.0, 0.9 * err ** (-1.0 / (self.scheme.order + 1)))
                    dt = float(np.clip(h * grow, dt_min, dt_max))
                if on_step is not None:
                    on_step(self.t, self.stats.steps)
                if self.progress and time.perf_counter() - last_print > 2.0:
                    last_print = time.perf_counter()
                    self.print(f"  t = {self.t:.4e} s  step {self.stats.steps}  dt = {h:.3e} s  "
                               f"SNES its {stats.snes_its}")
                if self.comm.allreduce(sig.raised, op=MPI.MAX):
                    if on_interrupt is not None:
                        on_interrupt(self.t, self.stats.steps)
                    raise Interrupted(f"interrupted by signal at t = {self.t:.6g} s "
                                      f"(step {self.stats.steps}); state written")

