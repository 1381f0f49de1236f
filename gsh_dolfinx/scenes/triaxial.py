"""Homogeneous triaxial compression at constant lateral stress, density evolving (element test).

The axial strain rate is prescribed, v_zz = -rate (compression along z), and the lateral
rate L_xx = L_yy = c is an unknown of the model (model.StressControl), fixed at every step
by the lateral total stress (sigma_xx + sigma_yy)/2 = `lateral_stress`. The sample is
axisymmetric, so u* has the single component along (2zz - xx - yy)/sqrt 6. Since
v_ll = 2c - rate != 0, density (2c-1), bulk viscosity and the reversible compression
heating of T_g are solved too. The sample starts from the isotropic state whose total
pressure equals the lateral stress.

The output is the classical triaxial diagram: stress ratio q/P = (sigma_zz - sigma_xx)/P
and volumetric strain eps_v = ln(rho/rho0) (> 0 compaction, < 0 dilatancy) against the axial
strain eps_a = rate t.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI

from .. import elements as el
from .. import theory as th
from ..model import Fields, StressControl
from ..params import Parameters
from ..validation import check_all, setting

SUMMARY = "triaxial compression at constant lateral stress (mixed control), density evolving"
FIELDS = Fields(shear=("2zz-xx-yy",), compression=True, temperature=True, density=True)
TERMS = el.SHEAR_TERMS | {"bulk_viscosity", "compression_heating"}
LATERAL = np.diag([1.0, 1.0, 0.0])


@dataclass(frozen=True)
class Options:
    """Settings of the triaxial element test (all settable with --set name=value)."""

    rate: float = setting(1.0, "axial compression rate -v_zz [1/s]", 0.0, 1e6, lo_open=True)
    lateral_stress: float = setting(5e4, "lateral total stress sigma_xx = sigma_yy [Pa]", 0.0, 1e9, lo_open=True)
    density: float = setting(1500.0, "initial density rho0 [kg/m^3] (rho_lp < rho0 < rho_cp)", 0.0, 1e5,
                             lo_open=True)
    T0_fraction: float = setting(1.0, "initial T_g over the steady T_g at v_s = sqrt(2/3) rate", 0.0, 100.0,
                                 lo_open=True)
    strain: float = setting(0.05, "final axial strain eps_a", 0.0, 0.5, lo_open=True)
    strain_step: float = setting(2e-5, "axial strain increment per step", 1e-9, 1e-2)
    integrator: str = setting("bdf2", "time integrator", choices=("be", "bdf2"))
    output_every: int = setting(100, "write XDMF fields every N steps", 1, 10**9)

    def __post_init__(self) -> None:
        check_all(self)


def initial_temperature(opts: Options, p: Parameters) -> float:
    """T0: a fraction of the steady T_g at the shear rate of isochoric axial compression, sqrt(2/3) rate."""
    return opts.T0_fraction * th.steady_temperature(np.sqrt(2.0 / 3.0) * opts.rate, 0.0, opts.density, p)


def initial_pressure(opts: Options, p: Parameters) -> float:
    """P_Delta of the isotropic start whose total pressure (1-alpha) P_Delta + P_T equals the lateral stress."""
    T0, rho = initial_temperature(opts, p), opts.density
    return (opts.lateral_stress - th.seismic_pressure(T0, rho, p)) / (1.0 - th.alpha(T0, rho, p))


def triaxial_history(opts: Options, p: Parameters, out_dir: Path | None = None, log=print) -> dict:
    """Run the compression; the state after every step as arrays (u_B: u* along (2zz-xx-yy)/sqrt 6)."""
    comm = MPI.COMM_WORLD

    def L(t: float) -> np.ndarray:
        """The prescribed part of the velocity gradient: axial compression along z."""
        return np.diag([0.0, 0.0, -opts.rate])
    control = StressControl(gradient=LATERAL, stress=LATERAL / 2, target=lambda t: opts.lateral_stress,
                            scale=opts.lateral_stress)
    model = el.homogeneous_model(comm, p, L, initial_pressure(opts, p), initial_temperature(opts, p),
                                 integrator=opts.integrator, rho=opts.density, fields=FIELDS, terms=TERMS,
                                 stress_control=(control,))
    st = model.state(model.w)
    sigma = model.total_stress(st)
    exprs = dict(sigma_zz=sigma[2, 2], sigma_xx=sigma[0, 0], P=ufl.tr(sigma) / 3,
                 sigma_s=ufl.sqrt(ufl.inner(ufl.dev(sigma), ufl.dev(sigma))), u_B=st.ustar[2, 2] * np.sqrt(1.5),
                 Delta=st.Delta, T_g=st.T, rho=st.rho, L_xx=st.L[0, 0])
    probe = el.CellProbe(model, exprs)
    writer = el.field_writer(model, out_dir) if out_dir is not None else None
    rows = []
    stepper = el.time_stepper(model, opts.integrator)

    def record(t: float, step: int) -> None:
        its = stepper.stats.snes_its_per_step[-1] if stepper.stats.snes_its_per_step else 0
        cell = probe()
        rows.append([t, opts.rate * t, its] + [cell[k] for k in exprs])
        if writer is not None and step > 0 and step % opts.output_every == 0:
            writer.write(t)
    if writer is not None:
        writer.write(0.0)
    record(0.0, 0)
    dt = opts.strain_step / opts.rate
    n = max(1, round(opts.strain / opts.strain_step))
    t0 = time.perf_counter()
    stepper.run(n * dt, dt, on_step=record)
    if writer is not None and stepper.stats.steps % opts.output_every != 0:
        writer.write(stepper.t)                     # the end state is always in the XDMF files
    wall = time.perf_counter() - t0
    series = {k: np.array(c) for k, c in zip(["t", "eps_a", "snes_its", *exprs], np.array(rows).T)}
    series["q_over_P"] = (series["sigma_zz"] - series["sigma_xx"]) / series["P"]
    series["eps_v"] = np.log(series["rho"] / opts.density)
    its = series["snes_its"][1:]
    log(f"  triaxial at {opts.rate:g} /s, lateral {opts.lateral_stress:.3g} Pa: {stepper.stats.steps} steps, "
        f"SNES its max {int(its.max())}, mean {its.mean():.2f}, {wall:.2f} s")
    return dict(series=series, steps=stepper.stats.steps, snes_its_max=int(its.max()),
                snes_its_mean=float(its.mean()), wall_time_s=wall,
                fields=[pth.name for pth in writer.paths()] if writer is not None else [])


def plot(series: dict, opts: Options, path: Path) -> None:
    """Stress ratio and volumetric strain against axial strain."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax_q, ax_v) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    ax_q.plot(series["eps_a"], series["q_over_P"])
    ax_q.set(xlabel="axial strain eps_a", ylabel="q / P = (sigma_zz - sigma_xx) / P",
             title=f"triaxial, sigma_xx = {opts.lateral_stress:.3g} Pa, rho0 = {opts.density:g}")
    ax_v.plot(series["eps_a"], series["eps_v"])
    ax_v.set(xlabel="axial strain eps_a", ylabel="eps_v = ln(rho/rho0) (> 0 compaction)",
             title="volumetric strain")
    for ax in (ax_q, ax_v):
        ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(opts: Options, p: Parameters, out_dir: Path, log=print) -> dict:
    """The scene: triaxial history, plot and fields."""
    log("triaxial: homogeneous compression at constant lateral stress (mixed control), density evolving")
    hist = triaxial_history(opts, p, out_dir, log)
    s = hist.pop("series")
    lateral_error = float(np.max(np.abs(s["sigma_xx"] / opts.lateral_stress - 1)))
    log(f"  final q/P = {s['q_over_P'][-1]:.4f}, eps_v = {s['eps_v'][-1]:.3e}; lateral stress held to "
        f"{lateral_error:.1e}")
    if MPI.COMM_WORLD.rank == 0:
        plot(s, opts, out_dir / "triaxial.png")
    MPI.COMM_WORLD.barrier()
    return dict(hist, final={k: float(v[-1]) for k, v in s.items()}, lateral_stress_rel_error=lateral_error,
                plot="triaxial.png")
