"""Homogeneous simple shear at a constant rate, with an optional load/unload reversal (element test).

A sample at isotropic prestress P_Delta (Delta0 from theory.isotropic_compression) and
granular temperature T0 is sheared, v_x = gamma_dot y, so L = [[0, gamma_dot, 0], 0, 0]
and v_s = gamma_dot/sqrt 2. The velocity is not solved: the homogeneous DG0 model (one cell per rank, elements.py)
evolves u*_xy, Delta and T_g by 2c-8, 2c-7xx and 2c-4 and the stress is 2c-2/2c-2a.
Density is constant (v_ll = 0). The run has these legs:

1. loading: gamma_dot > 0 up to the shear strain eps_s = `strain` (eps_s = int v_s dt);
2. unloading (if `unload_strain` > 0): gamma_dot reversed for eps_s = `unload_strain`,
   then, for `cycles` > 1, reloading and unloading by the same strain in turn
   (`cycles` unloading legs in all);
3. settling (if `settle`): the last rate kept, steps growing geometrically, until many
   relaxation times have passed; the end state is compared with the critical state
   (3b-3a with the full total stress, theory.critical_state).

What it shows: the rise of stress towards the critical state, its independence of the
rate in the hypoplastic regime, and the load/unload slopes d u_s/d eps = (1-alpha) -/+
Lambda u_s of eq. 3b-3 (eps the signed strain), i.e. the hysteresis of paper Fig. 2.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .. import elements as el
from .. import theory as th
from ..params import Parameters
from ..validation import check_all, setting

SUMMARY = "homogeneous simple shear: approach to the critical state, rate independence, load/unload slopes"
FIELDS = el.SHEAR_FIELDS
TERMS = el.SHEAR_TERMS

LOAD, UNLOAD, SETTLE, RELOAD = 0, 1, 2, 3
SKIP = 6        # steps after a reversal left out of the slope fit (see reversal_slopes)


@dataclass(frozen=True)
class Options:
    """Settings of the simple-shear element test (all settable with --set name=value)."""

    rate: float = setting(1.0, "shear rate gamma_dot of v_x = gamma_dot y [1/s]", 0.0, 1e8, lo_open=True)
    pressure: float = setting(5e4, "initial isotropic elastic pressure P_Delta [Pa]", 0.0, 1e9, lo_open=True)
    shear0: float = setting(0.0, "initial elastic shear strain u*_xy", -1e-2, 1e-2)
    T0_fraction: float = setting(1.0, "initial T_g as a fraction of the steady T_g at the rate",
                                 0.0, 100.0, lo_open=True)
    strain: float = setting(0.01, "shear strain eps_s = int v_s dt of the loading leg", 0.0, 10.0, lo_open=True)
    unload_strain: float = setting(0.004, "shear strain of the reversed leg (0: monotonic)", 0.0, 10.0)
    cycles: int = setting(2, "unloading legs, each but the last followed by reloading by unload_strain",
                          1, 1000)
    strain_step: float = setting(1e-5, "strain increment per step during the legs", 1e-9, 1e-2)
    integrator: str = setting("bdf2", "time integrator", choices=("be", "cn", "bdf2"))
    settle: bool = setting(True, "continue at the last rate to the steady (critical) state",
                           choices=(True, False))
    settle_times: float = setting(1e4, "settling time in units of the slowest relaxation time", 1.0, 1e12)
    fit_points: int = setting(10, "points on each side of the reversal used to measure the slopes", 4, 10**6)
    output_every: int = setting(50, "write XDMF fields every N steps of the legs", 1, 10**9)

    def __post_init__(self) -> None:
        check_all(self)


def steady_temperature(opts: Options, p: Parameters, rho: float) -> float:
    """Steady T_g of 2c-6 at the scene's shear rate."""
    return th.steady_temperature(el.shear_rate(opts.rate), 0.0, rho, p)


def shear_history(opts: Options, p: Parameters, out_dir: Path | None = None, log=print) -> dict:
    """Run the legs; the cell state after every step as arrays (t, eps, eps_s, leg, snes_its, CELL_QUANTITIES)."""
    comm = MPI.COMM_WORLD
    rho = p.rho_ref
    v_s = el.shear_rate(opts.rate)
    direction = [1.0]                                # sign of gamma_dot, switched between legs
    model = el.homogeneous_model(comm, p, el.simple_shear(lambda t: direction[0] * opts.rate),
                                 opts.pressure, opts.T0_fraction * steady_temperature(opts, p, rho),
                                 opts.shear0, opts.integrator, rho)
    stepper = el.time_stepper(model, opts.integrator)
    probe = el.CellProbe(model)
    writer = el.field_writer(model, out_dir) if out_dir is not None else None
    rows: list[list[float]] = []
    strain = dict(eps=0.0, eps_s=0.0, t=0.0, leg=LOAD, written=0.0)

    def record(t: float, step: int) -> None:
        dt = t - strain["t"]
        strain.update(t=t, eps=strain["eps"] + direction[0] * v_s * dt, eps_s=strain["eps_s"] + v_s * dt)
        cell = probe()
        its = stepper.stats.snes_its_per_step[-1] if stepper.stats.snes_its_per_step else 0
        rows.append([t, strain["eps"], strain["eps_s"], strain["leg"], its] + [cell[k] for k in el.CELL_QUANTITIES])
        if writer is not None and strain["leg"] != SETTLE and step > 0 and step % opts.output_every == 0:
            writer.write(t)
            strain["written"] = t

    if writer is not None:
        writer.write(0.0)
    record(0.0, 0)
    dt = opts.strain_step / v_s
    t0 = time.perf_counter()
    legs = [(LOAD, 1.0, opts.strain)]
    if opts.unload_strain > 0:
        for k in range(opts.cycles):
            legs += [(RELOAD, 1.0, opts.unload_strain)] * (k > 0) + [(UNLOAD, -1.0, opts.unload_strain)]
    for leg, sign, eps in legs:
        if sign != direction[0]:
            stepper.dt_prev = None                  # the rate jumps: restart BDF2 with one BE step
        direction[0] = sign
        strain["leg"] = leg
        n = max(1, round(eps / opts.strain_step))
        stepper.run(stepper.t + n * dt, dt, on_step=record)
    if opts.settle:
        strain["leg"] = SETTLE
        tau = max(el.relaxation_times(v_s, rho, p).values())
        el.settle(stepper, dt, stepper.t + opts.settle_times * tau, on_step=record)
    if writer is not None and strain["written"] != stepper.t:
        writer.write(stepper.t)                     # the end state is always in the XDMF files
    wall = time.perf_counter() - t0
    series = {name: np.array(col) for name, col in
              zip(["t", "eps", "eps_s", "leg", "snes_its", *el.CELL_QUANTITIES], np.array(rows).T)}
    its = series["snes_its"][1:]
    log(f"  shear at gamma_dot = {opts.rate:.3g} /s: {stepper.stats.steps} steps, SNES its per step "
        f"max {int(its.max())}, mean {its.mean():.2f}, {wall:.2f} s")
    return dict(series=series, steps=stepper.stats.steps, rejected=stepper.stats.rejected,
                snes_its_max=int(its.max()), snes_its_mean=float(its.mean()), wall_time_s=wall,
                fields=[pth.name for pth in writer.paths()] if writer is not None else [])


def final_state(series: dict) -> dict[str, float]:
    """The cell state after the last step."""
    return {k: float(series[k][-1]) for k in el.CELL_QUANTITIES}


def first_reversal(series: dict) -> int:
    """Index of the last point of the first loading leg."""
    return int(np.nonzero(series["leg"] == UNLOAD)[0][0]) - 1


def reversal_slopes(series: dict, opts: Options, p: Parameters) -> dict[str, float]:
    """d u_s/d eps just before and after the reversal (cubic fits) against (1-alpha) -/+ Lambda u_s (3b-3)."""
    eps, u = series["eps"], series["u_xy"]
    i_r = first_reversal(series)
    n = opts.fit_points
    # The first step after the jump of gamma_dot is a BE step (BDF2 restarts); its O(dt^2) error
    # becomes, through BDF2's parasitic root 1/3, a shift of the later points that settles within a
    # few steps: the unloading fit starts SKIP points after the reversal and is extrapolated to it.
    before, after = slice(i_r - n, i_r + 1), slice(i_r + SKIP, i_r + SKIP + n)

    def slope_at(sl: slice) -> float:
        x = eps[sl] - eps[i_r]
        return float(np.polyfit(x, u[sl], 3)[-2])           # derivative of the cubic at eps_r
    rho = p.rho_ref
    v_s = el.shear_rate(opts.rate)
    T = steady_temperature(opts, p, rho)
    Lam = el.hypoplastic_Lambda(v_s, rho, p)
    a = th.alpha(T, rho, p)
    u_r = float(abs(u[i_r]))
    return dict(u_reversal=u_r, Lambda=Lam, alpha=a,
                loading=slope_at(before), unloading=slope_at(after),
                loading_theory=(1 - a) - Lam * u_r, unloading_theory=(1 - a) + Lam * u_r)


def plot(series: dict, crit: th.CriticalState, slopes: dict | None, opts: Options, path: Path) -> None:
    """Stress and elastic strain against strain; T_g and the distance to the critical state against time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    legs = series["leg"] != SETTLE
    fig, (ax_s, ax_u, ax_c) = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    eps = series["eps"][legs]
    ax_s.plot(eps, -series["sigma_xy"][legs] / 1e3, label="shear stress -sigma_xy (|.| = sigma_s/sqrt 2)")
    ax_s.plot(eps, series["P"][legs] / 1e3, label="P")
    ax_s.axhline(crit.sigma_s / np.sqrt(2) / 1e3, color="C0", ls=":", lw=1, label="critical state (3b-3a)")
    ax_s.axhline(crit.P / 1e3, color="C1", ls=":", lw=1)
    ax_s.set(xlabel="signed shear strain eps = int sign(gamma_dot) v_s dt", ylabel="stress [kPa]",
             title=f"simple shear, gamma_dot = {opts.rate:g} /s")
    ax_s.legend(fontsize=7, loc="lower left")
    ax_u.plot(eps, series["u_xy"][legs] * 1e3, label="u*_xy")
    ax_u.plot(eps, series["Delta"][legs] * 1e3, label="Delta")
    ax_u.axhline(crit.u_s * 1e3, color="C0", ls=":", lw=1)
    ax_u.axhline(crit.Delta * 1e3, color="C1", ls=":", lw=1)
    if slopes is not None:
        i_r = first_reversal(series)
        e_r, u_r = series["eps"][i_r], series["u_xy"][i_r]
        de = np.linspace(-1, 1, 3) * 0.08 * max(opts.unload_strain, 1e-6)
        for key, ls in (("loading_theory", "--"), ("unloading_theory", "-.")):
            ax_u.plot(e_r + de, (u_r + slopes[key] * de) * 1e3, "k", ls=ls, lw=1,
                      label=f"3b-3 {key.split('_')[0]}: {slopes[key]:.3f}")
    ax_u.set(xlabel="signed shear strain eps", ylabel="elastic strain [1e-3]", title="elastic strain")
    ax_u.legend(fontsize=8)
    t = series["t"][1:]
    for k in ("T_g", "u_s", "Delta", "P", "sigma_s"):
        ax_c.loglog(t, np.abs(series[k][1:] / getattr(crit, k) - 1) + 1e-17, label=k)
    ax_c.set(xlabel="t [s]", ylabel="|x / x_critical - 1|", title="approach to the critical state")
    ax_c.legend(fontsize=8)
    ax_c.grid(True, which="major", alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(opts: Options, p: Parameters, out_dir: Path, log=print) -> dict:
    """The scene: shear history, critical-state comparison, reversal slopes, plot and fields."""
    log("shear: homogeneous simple shear on one cell, GSH against the critical state 3b-3a and slopes 3b-3")
    hist = shear_history(opts, p, out_dir, log)
    series = hist.pop("series")
    rho = p.rho_ref
    crit = th.critical_state(el.shear_rate(opts.rate), rho, p)
    end = final_state(series)
    result = dict(hist, final_state=end, critical_state=crit.__dict__)
    if opts.settle:
        result["critical_state_rel_errors"] = el.relative_errors(end, crit)
        log("  relative error against the critical state: " + ", ".join(
            f"{k} {v:.1e}" for k, v in result["critical_state_rel_errors"].items()))
    slopes = reversal_slopes(series, opts, p) if opts.unload_strain > 0 else None
    if slopes is not None:
        result["reversal_slopes"] = slopes
        log(f"  slopes d u_s/d eps at u_s = {slopes['u_reversal']:.3e}: loading {slopes['loading']:.5f} "
            f"(3b-3: {slopes['loading_theory']:.5f}), unloading {slopes['unloading']:.5f} "
            f"(3b-3: {slopes['unloading_theory']:.5f})")
    if MPI.COMM_WORLD.rank == 0:
        plot(series, crit, slopes, opts, out_dir / "shear.png")
    MPI.COMM_WORLD.barrier()
    result["plot"] = "shear.png"
    return result
