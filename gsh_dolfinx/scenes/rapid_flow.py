"""Steady homogeneous simple shear over many decades of shear rate: GSH's three regimes in one curve.

Each shear rate v_s is run on the homogeneous DG0 model (one cell per rank, elements.py)
to its steady state by backward-Euler steps growing geometrically from a fraction of the fastest relaxation
time to 1e8 times the slowest one (pseudo-transient continuation; the last steps are
Newton solves of the steady equations, whose solution BE reproduces exactly). The
rates are taken in ascending order, each starting from the previous steady state.
The steady state is the critical state of 3b-3a with the full total stress 2c-2/2c-2a
and the steady T_g of 2c-6, compared point by point with theory.critical_state.

Regimes (GSH_MODEL.md): quasi-elastic (T_g = eta1 v_s^2/gamma0, gamma1 T_g << gamma0):
the relaxation lambda T_g / v_s per unit strain vanishes, so u_c ~ 1/v_s grows without
bound and the steady state leaves the Coulomb yield surface (it is never reached in a
real sample, which yields first: the quasi-elastic regime is elastic loading);
hypoplastic (T_g = v_s sqrt(eta1/gamma1)): u_c, Delta_c and the stresses are rate
independent (slope 0); rapid flow: the viscous stress eta1 T_g v_s and the seismic
pressure P_T ~ T_g^2 grow like v_s^2 (Bagnold), P, sigma_s = e1 + e2 v_s^2 ('sum stress df').
At constant density (this scene) e1 is the critical-state elastic stress of glass beads,
so Bagnold scaling takes over only at v_s ~ 1e4 /s; in a real rapid flow the density
drops and e1 with it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .. import elements as el
from .. import theory as th
from ..params import Parameters
from ..validation import ParameterError, check_all, setting

SUMMARY = "steady simple shear from 1e-6 to 1e6 /s: quasi-elastic, rate-independent and Bagnold (v_s^2) regimes"
FIELDS = el.SHEAR_FIELDS
TERMS = el.SHEAR_TERMS
QUANTITIES = ("T_g", "u_s", "Delta", "P", "sigma_s")


@dataclass(frozen=True)
class Options:
    """Settings of the rapid-flow sweep (all settable with --set name=value)."""

    rate_min: float = setting(1e-6, "smallest shear rate v_s = |v*| [1/s]", 0.0, 1e10, lo_open=True)
    rate_max: float = setting(1e6, "largest shear rate v_s [1/s]", 0.0, 1e10, lo_open=True)
    points_per_decade: int = setting(4, "shear rates per decade", 1, 1000)
    pressure: float = setting(5e4, "isotropic elastic pressure P_Delta of the initial state [Pa]",
                              0.0, 1e9, lo_open=True)
    growth: float = setting(2.0, "growth factor of the pseudo-transient BE steps", 1.01, 1e3)
    settle_times: float = setting(1e8, "last BE step in units of the slowest relaxation time", 10.0, 1e14)

    def __post_init__(self) -> None:
        check_all(self)
        if not self.rate_max > self.rate_min:
            raise ParameterError(f"'rate_max' = {self.rate_max:g} must exceed rate_min = {self.rate_min:g}")

    def rates(self) -> np.ndarray:
        """The shear rates v_s of the sweep, log-spaced, both ends included."""
        decades = math.log10(self.rate_max / self.rate_min)
        n = max(2, round(decades * self.points_per_decade) + 1)
        return np.geomspace(self.rate_min, self.rate_max, n)


def steady_sweep(opts: Options, p: Parameters, out_dir: Path | None = None, log=print) -> dict:
    """The solver's steady state at every rate (ascending), with Newton statistics."""
    comm = MPI.COMM_WORLD
    rho = p.rho_ref
    rates = opts.rates()
    gamma_dot = [el.gamma_dot_of(rates[0])]                # set per rate
    model = el.homogeneous_model(comm, p, el.simple_shear(lambda t: gamma_dot[0]), opts.pressure,
                                 th.steady_temperature(rates[0], 0.0, rho, p), integrator="be", rho=rho)
    stepper = el.time_stepper(model, "be")
    probe = el.CellProbe(model)
    writer = el.field_writer(model, out_dir) if out_dir is not None else None
    rows, its_max, steps = [], [], []
    t0 = time.perf_counter()
    for v_s in rates:
        gamma_dot[0] = el.gamma_dot_of(v_s)
        taus = el.relaxation_times(v_s, rho, p)
        stepper.reset()
        n = el.settle(stepper, 0.1 * min(taus.values()), opts.settle_times * max(taus.values()), opts.growth)
        cell = probe()
        rows.append([cell[k] for k in QUANTITIES])
        its_max.append(max(stepper.stats.snes_its_per_step))
        steps.append(n)
        if writer is not None:
            writer.write(float(v_s))                        # XDMF "time" = the shear rate v_s
    wall = time.perf_counter() - t0
    data = {k: np.array(col) for k, col in zip(QUANTITIES, np.array(rows).T)}
    log(f"  {len(rates)} rates from {rates[0]:.1e} to {rates[-1]:.1e} /s: {sum(steps)} BE steps, "
        f"SNES its per step max {max(its_max)}, {wall:.2f} s")
    return dict(v_s=rates, solver=data, snes_its_max=np.array(its_max), steps=np.array(steps),
                wall_time_s=wall, fields=[pth.name for pth in writer.paths()] if writer is not None else [])


def closed_form(rates: np.ndarray, p: Parameters) -> dict[str, np.ndarray]:
    """theory.critical_state at every rate."""
    crit = [th.critical_state(float(v), p.rho_ref, p) for v in rates]
    return {k: np.array([getattr(c, k) for c in crit]) for k in QUANTITIES}


def log_slopes(rates: np.ndarray, values: np.ndarray) -> np.ndarray:
    """d ln X / d ln v_s by second-order finite differences on the log grid."""
    return np.gradient(np.log(values), np.log(rates))


def regime_bounds(p: Parameters) -> dict[str, float]:
    """Shear rates of the crossovers: gamma1 T_g = gamma0, viscous = elastic shear stress, Coulomb yield."""
    rho = p.rho_ref

    def bisect(f, lo: float, hi: float) -> float:
        for _ in range(200):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
        return math.sqrt(lo * hi)
    fac = (p.rho_cp - rho) / (p.rho_cp - p.rho_ref)

    def viscous_excess(v: float) -> float:
        c = th.critical_state(v, rho, p)
        viscous = p.eta1 * fac**p.n_eta1 * c.T_g * v
        return viscous - (c.sigma_s - viscous)

    def yield_excess(v: float) -> float:
        c = th.critical_state(v, rho, p)
        return math.sqrt(2 * p.B_over_A) - c.u_s / c.Delta      # > 0 inside the Coulomb yield (2b-3)
    g0, g1 = p.gamma0 * fac**p.n_gamma0, p.gamma1 * fac**p.n_gamma1
    T_cross = g0 / g1                                           # gamma1 T = gamma0
    v_qe = math.sqrt((g0 * T_cross + g1 * T_cross**2) / (p.eta1 * fac**p.n_eta1))
    return dict(quasi_elastic=v_qe, bagnold=bisect(viscous_excess, 1e-3, 1e12),
                coulomb_yield=bisect(yield_excess, 1e-14, 1e3))


def plot(sweep: dict, theory: dict, slopes: dict, bounds: dict, path: Path) -> None:
    """Steady stresses, T_g and log-slopes against v_s, regimes shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    v = sweep["v_s"]
    fig, (ax_s, ax_k, ax_t) = plt.subplots(1, 3, figsize=(15, 4.3), constrained_layout=True)
    for ax in (ax_s, ax_k, ax_t):
        ax.axvspan(v[0] / 3, bounds["quasi_elastic"], color="C2", alpha=0.08)
        ax.axvspan(bounds["bagnold"], v[-1] * 3, color="C3", alpha=0.08)
        ax.axvline(bounds["coulomb_yield"], color="k", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlim(v[0] / 3, v[-1] * 3)
        ax.set_xlabel("shear rate v_s = |v*| [1/s]")
    for name, color in (("P", "C1"), ("sigma_s", "C0")):
        ax_s.plot(v, theory[name], color=color, lw=1)
        ax_s.plot(v, sweep["solver"][name], "o", color=color, mfc="none", ms=4, label=f"{name} (GSH run)")
        ax_k.plot(v, slopes[name], "o-", color=color, ms=3, lw=1, label=f"d ln {name} / d ln v_s")
    ax_s.set(yscale="log", ylabel="steady stress [Pa]",
             title="critical state: circles GSH run, lines 3b-3a + 2c-2")
    ymin, ymax = ax_s.get_ylim()
    for x, text in ((math.sqrt(v[0] * bounds["quasi_elastic"]), "quasi-elastic"),
                    (math.sqrt(bounds["quasi_elastic"] * bounds["bagnold"]), "rate independent"),
                    (math.sqrt(bounds["bagnold"] * v[-1]), "Bagnold ~ v_s^2")):
        if v[0] <= x <= v[-1]:
            ax_s.text(x, ymin * 1.5, text, ha="center", fontsize=9)
    if v[0] <= bounds["coulomb_yield"] <= v[-1]:
        ax_s.text(bounds["coulomb_yield"] * 1.3, ymax / 10, "left of the dotted line:\noutside Coulomb yield",
                  fontsize=8)
    ax_s.legend(fontsize=8, loc="upper center")
    for level in (-2, -1, 0, 2):
        ax_k.axhline(level, color="gray", lw=0.5)
    ax_k.set(ylabel="local slope", title="log-slopes: -2/-1 quasi-elastic, 0 plateau, 2 Bagnold")
    ax_k.legend(fontsize=8)
    ax_t.plot(v, theory["T_g"], "k", lw=1, label="steady T_g (2c-6)")
    ax_t.plot(v, sweep["solver"]["T_g"], "o", color="C4", mfc="none", ms=4, label="GSH run")
    ax_t.set(yscale="log", ylabel="T_g", title="T_g ~ v_s^2 (quasi-elastic), ~ v_s (above)")
    ax_t.legend(fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(opts: Options, p: Parameters, out_dir: Path, log=print) -> dict:
    """The scene: steady sweep, comparison with the critical state, slopes, regimes, plot and fields."""
    log("rapid_flow: steady homogeneous shear over the rates, GSH against 3b-3a, 2c-6 and the v_s^2 law")
    sweep = steady_sweep(opts, p, out_dir, log)
    v = sweep["v_s"]
    theory = closed_form(v, p)
    errors = {k: float(np.max(np.abs(sweep["solver"][k] / theory[k] - 1))) for k in QUANTITIES}
    slopes = {k: log_slopes(v, sweep["solver"][k]) for k in ("P", "sigma_s", "T_g")}
    bounds = regime_bounds(p)
    log("  max relative error against the critical state: " + ", ".join(f"{k} {e:.1e}" for k, e in errors.items()))
    log(f"  slopes at v_s = {v[0]:.0e}, ~1, {v[-1]:.0e}: P " + ", ".join(
        f"{slopes['P'][i]:+.4f}" for i in (0, int(np.argmin(abs(np.log(v)))), -1))
        + "; sigma_s " + ", ".join(f"{slopes['sigma_s'][i]:+.4f}" for i in (0, int(np.argmin(abs(np.log(v)))), -1)))
    if MPI.COMM_WORLD.rank == 0:
        plot(sweep, theory, slopes, bounds, out_dir / "rapid_flow.png")
    MPI.COMM_WORLD.barrier()
    return dict(v_s=v, solver={k: a for k, a in sweep["solver"].items()}, critical_state=theory,
                max_rel_errors=errors, log_slopes=slopes, regime_bounds=bounds,
                snes_its_max=int(sweep["snes_its_max"].max()), steps=int(sweep["steps"].sum()),
                sweep_wall_time_s=sweep["wall_time_s"], fields=sweep["fields"], plot="rapid_flow.png")
