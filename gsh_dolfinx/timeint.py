"""Time integration of M d_t y = F(y): backward Euler, Crank-Nicolson, variable-step BDF2.

Each step solves  M (c0 y + c1 y_n + c2 y_(n-1))/dt = b0 F(y) + b1 F(y_n).
Adaptive steps use the difference between the solution and an explicit
extrapolation of the history (order p) as an estimate of the local error; a step
whose estimate exceeds the tolerance, or whose Newton solve fails, is rejected and
retried with a smaller step, a bounded number of times.

A run can be checkpointed (w1, w2, t, step, dt_prev and the error-estimate history)
every N steps and when SIGINT/SIGTERM arrives; `TimeStepper.read_checkpoint` continues
it so that the restarted run equals the uninterrupted one to round-off.
"""

from __future__ import annotations

import signal
import time
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from mpi4py import MPI

from dolfinx import fem

from .model import GSHModel
from .nonlinear import NonlinearSolver, SolveStats, bound_temperature
from .validation import ParameterError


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

    def plus(self, other: "StepperStats") -> "StepperStats":
        """The counts of two runs together."""
        return StepperStats(self.steps + other.steps, self.rejected + other.rejected,
                            self.snes_its + other.snes_its, self.ksp_its + other.ksp_its,
                            self.snes_its_per_step + other.snes_its_per_step)

    def summary(self) -> dict:
        """The counts as a dict for summary.json (the per-step list reduced to its maximum)."""
        d = asdict(self)
        per_step = d.pop("snes_its_per_step")
        d["max_snes_its_per_step"] = max(per_step, default=0)
        return d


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


@dataclass
class RunContext:
    """What a runner asks of every TimeStepper a scene creates: checkpoints, signals, counts."""

    checkpoint: Path | None = None     # where to write checkpoints (None: never)
    every: int = 0                     # also every N accepted steps (0: only on a signal)
    signals: _Signals | None = None    # SIGINT/SIGTERM caught for the whole run
    steppers: list = field(default_factory=list)

    def stats(self) -> dict:
        """Counts of all registered steppers, summed and per stepper, for summary.json."""
        each = [s.total_stats() for s in self.steppers]
        total = StepperStats()
        for st in each:
            total = total.plus(st)
        return dict(total.summary(), steppers=[st.summary() for st in each])


_CONTEXT: RunContext | None = None


@contextmanager
def run_context(checkpoint: Path | None = None, every: int = 0) -> Iterator[RunContext]:
    """Within this block every new TimeStepper registers, checkpoints and honours SIGINT/SIGTERM."""
    global _CONTEXT
    if every < 0:
        raise ParameterError(f"checkpoint_every = {every} is out of range (allowed: >= 0)")
    previous = _CONTEXT
    with _Signals() as sig:
        _CONTEXT = RunContext(checkpoint=None if checkpoint is None else Path(checkpoint),
                              every=every, signals=sig)
        try:
            yield _CONTEXT
        finally:
            _CONTEXT = previous


class TimeStepper:
    """Advances a GSHModel in time with one scheme, fixed or adaptive steps."""

    show_progress = True     # a progress line every 2 s of stepping (time, step, dt, SNES its); gsh --quiet

    def __init__(self, model: GSHModel, integrator: Scheme, solver_options: dict | None = None,
                 max_reductions: int = 8, progress: bool | None = None, print_fn: Callable | None = None):
        if max_reductions < 0:
            raise ParameterError(f"max_reductions = {max_reductions} is out of range (allowed: >= 0)")
        self.model, self.scheme = model, integrator
        self.solver = NonlinearSolver(model.residual, model.jacobian, model.w, model.bcs,
                                      model.is_linear, solver_options)
        bound_temperature(self.solver, model)   # T_g >= 0 where solved; opt out: snes_type newtonls
        self.max_reductions = max_reductions
        self.progress = TimeStepper.show_progress if progress is None else progress
        self.print = print_fn or self._print_on_rank0
        self.comm = model.mesh.comm
        self.t = 0.0
        self.dt_prev: float | None = None
        self.stats = StepperStats()
        self.past_stats = StepperStats()        # runs before the last reset()
        self._coeffs = None
        self._history: list[np.ndarray] = []    # accepted states for the error estimate
        self._times: list[float] = []
        self._resume_dt: float | None = None    # next adaptive step of a restored run
        self.context = _CONTEXT
        if self.context is not None:
            self.context.steppers.append(self)

    def reset(self, t: float = 0.0, dt_prev: float | None = None) -> None:
        """Restart the clock and counters (the model's state is left as it is)."""
        self.past_stats = self.past_stats.plus(self.stats)
        self.t, self.dt_prev = t, dt_prev
        self.stats = StepperStats()
        self._coeffs = None
        self._history, self._times, self._resume_dt = [], [], None
        self.solver.invalidate_jacobian()

    def total_stats(self) -> StepperStats:
        """Counts over every run of this stepper, including those before reset()."""
        return self.past_stats.plus(self.stats)

    def _print_on_rank0(self, *args) -> None:
        if self.comm.rank == 0:
            print(*args, flush=True)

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

    # ----- checkpoints -----
    def write_checkpoint(self, path: Path, dt_next: float | None = None) -> None:
        """Write w1, w2, t, step, dt_prev and the error-estimate history to HDF5 (collective)."""
        from .output import write_checkpoint
        functions = {"w1": self.model.w1, "w2": self.model.w2}
        for i, y in enumerate(self._history):
            f = fem.Function(self.model.W)
            f.x.array[:] = y
            functions[f"history{i}"] = f
        nan = float("nan")
        write_checkpoint(Path(path), functions, dict(
            t=self.t, step=self.stats.steps, dt_prev=nan if self.dt_prev is None else self.dt_prev,
            dt_next=nan if dt_next is None else dt_next, scheme=self.scheme.name,
            history_times=np.array(self._times, dtype=float)))

    def read_checkpoint(self, path: Path) -> dict:
        """Continue from a checkpoint of the same model and scheme (same rank count); its attributes."""
        from .output import read_checkpoint
        functions = {"w1": self.model.w1, "w2": self.model.w2}
        attrs = read_checkpoint(Path(path), functions)
        if str(attrs["scheme"]) != self.scheme.name:
            raise ValueError(f"checkpoint '{path}' was written by scheme '{attrs['scheme']}', "
                             f"this run uses '{self.scheme.name}'")
        times = [float(x) for x in np.atleast_1d(attrs["history_times"])]
        history = {f"history{i}": fem.Function(self.model.W) for i in range(len(times))}
        if history:
            read_checkpoint(Path(path), history)
        self.model.w.x.array[:] = self.model.w1.x.array
        self.t = float(attrs["t"])
        self.dt_prev = None if np.isnan(attrs["dt_prev"]) else float(attrs["dt_prev"])
        self.stats = StepperStats(steps=int(attrs["step"]))
        self._coeffs = None
        self._history = [history[f"history{i}"].x.array.copy() for i in range(len(times))]
        self._times = times
        self._resume_dt = None if np.isnan(attrs["dt_next"]) else float(attrs["dt_next"])
        self.solver.invalidate_jacobian()
        return attrs

    # ----- a whole run -----
    def _attempt(self, h: float, adaptive: bool, atol: float, rtol: float, dt_min: float):
        """Try a step from h, halving on Newton failure and shrinking on a large error estimate."""
        stats, err = None, 0.0
        for attempt in range(self.max_reductions + 1):
            stats = self.try_step(h)
            err = self.error_estimate(h, self._history, self._times, atol, rtol) if (
                adaptive and stats.converged) else 0.0
            if stats.converged and err <= 1.0:
                return h, stats, err
            self.stats.rejected += 1
            if attempt == self.max_reductions:
                break
            shrink = 0.5 if not stats.converged else max(0.2, 0.9 * err ** (-1.0 / (self.scheme.order + 1)))
            if h * shrink < dt_min:
                break
            h *= shrink
        self.model.w.x.array[:] = self.model.w1.x.array   # back to the last good state
        why = (f"Newton did not converge (SNES reason {stats.reason}, {stats.snes_its} iterations)"
               if not stats.converged else f"error estimate {err:.3g} above the tolerance")
        raise StepFailure(f"time step failed at t = {self.t:.6g} s: {why} after {attempt + 1} "
                          f"attempts down to dt = {h:.3g} s; the last good state is kept")

    def run(self, t_end: float, dt: float, on_step: Callable[[float, int], None] | None = None,
            adaptive: bool = False, atol: float = 1e-12, rtol: float = 1e-6,
            dt_min: float = 0.0, dt_max: float = np.inf, on_interrupt: Callable | None = None) -> None:
        """Advance to t_end; on_step(t, step) runs after every accepted step."""
        for name, value, ok, allowed in (("dt", dt, dt > 0, "> 0"), ("t_end", t_end, np.isfinite(t_end), "finite"),
                                         ("atol", atol, atol >= 0, ">= 0"), ("rtol", rtol, rtol >= 0, ">= 0"),
                                         ("dt_min", dt_min, 0 <= dt_min <= dt_max, f"0 <= dt_min <= dt_max = {dt_max}")):
            if not ok:
                raise ParameterError(f"{name} = {value} is out of range (allowed: {allowed})")
        if adaptive and atol == 0 and rtol == 0:
            raise ParameterError("atol = rtol = 0 leaves adaptive steps no tolerance (allowed: atol + rtol > 0)")
        t_span = t_end - self.t
        # a remainder below 1e-6 dt is the drift of summing many steps, not a step to take
        eps = max(1e-12 * max(abs(t_end), abs(t_span)), 1e-6 * dt)
        if not self._times or self._times[-1] != self.t:     # a fresh start, not a continuation
            self._history, self._times = [self.model.w1.x.array.copy()], [self.t]
        if adaptive and self._resume_dt is not None:
            dt = self._resume_dt
        self._resume_dt = None
        ctx = self.context
        last_print = time.perf_counter()
        with _Signals() if ctx is None or ctx.signals is None else nullcontext(ctx.signals) as sig:
            while self.t < t_end - eps:
                h, stats, err = self._attempt(min(dt, t_end - self.t), adaptive, atol, rtol, dt_min)
                self.accept(h, stats)
                self._history = (self._history + [self.model.w1.x.array.copy()])[-4:]
                self._times = (self._times + [self.t])[-4:]
                if adaptive:
                    grow = 2.0 if err == 0.0 else min(2.0, 0.9 * err ** (-1.0 / (self.scheme.order + 1)))
                    dt = float(np.clip(h * grow, dt_min, dt_max))
                if on_step is not None:
                    on_step(self.t, self.stats.steps)
                if self.progress and time.perf_counter() - last_print > 2.0:
                    last_print = time.perf_counter()
                    self.print(f"  t = {self.t:.4e} s  step {self.stats.steps}  dt = {h:.3e} s  "
                               f"SNES its {stats.snes_its}")
                if ctx is not None and ctx.checkpoint is not None and ctx.every \
                        and self.stats.steps % ctx.every == 0:
                    self.write_checkpoint(ctx.checkpoint, dt if adaptive else None)
                if self.comm.allreduce(sig.raised, op=MPI.MAX):
                    where = "no checkpoint"
                    if ctx is not None and ctx.checkpoint is not None:
                        self.write_checkpoint(ctx.checkpoint, dt if adaptive else None)
                        where = f"checkpoint {ctx.checkpoint}"
                    if on_interrupt is not None:
                        on_interrupt(self.t, self.stats.steps)
                    raise Interrupted(f"interrupted by signal at t = {self.t:.6g} s "
                                      f"(step {self.stats.steps}); state written ({where})")

