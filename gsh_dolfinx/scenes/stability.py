"""Stability scene: homogeneous samples driven where GSH is stiff or leaves its elastic range.

Three cases, each on a mesh whose cells all hold the same state (the velocity gradient
is prescribed, so the local equations 2c-4, 2c-7xx, 2c-8 are solved cell by cell):

- relaxation: a sample at rest, hot (T_g = T0) and sheared (u*_xy = u0), cools to the
  ambient T_a (2c-4) while its shear strain relaxes at rate lambda T_g (2c-8). With
  dt up to 1e6 tau_T this is the stiff test of the integrators; the closed form is
  d_t (T - T_a) = -(T - T_a)(gamma1 (T + T_a) + gamma0)/(rho b) (a logistic decay) and
  ln(u/u0) = -lambda int T dt.
- yield: simple shear at a held T_g from an isotropic prestress: u_s grows by
  (1 - alpha) v_s until the energy loses convexity at u_s/Delta = sqrt(2B/A) (2b-3);
  diagnostics.StateMonitor reports time and place, and stops the run if on_yield = stop.
- extension: uniaxial extension at T_g = 0 (elastic limit): Delta = Delta0 - v_ll t
  reaches 0 and the grains lose contact; reported likewise (on_contact_loss).

When a step fails for good (Newton, after the allowed reductions) the last good state
is written before the run stops with the message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ufl
from dolfinx.mesh import create_unit_interval
from mpi4py import MPI

from .. import material as mat
from .. import theory as th
from ..diagnostics import StateMonitor, check_density, check_mesh_file, read_mesh
from ..model import Fields, GSHModel, ModelSpec
from ..nonlinear import bound_temperature
from ..output import FieldWriter, TimeSeries, integral
from ..params import Parameters
from ..timeint import StepFailure, TimeStepper, scheme
from ..validation import ParameterError, check_all, setting

SUMMARY = "stiff T_g relaxation, Coulomb yield and loss of contact in a homogeneous sample, with diagnostics"
FIELDS = Fields(shear=("xy",), compression=True, temperature=True)
TERMS = frozenset({"softening", "shear_relaxation"})
CASES = ("relaxation", "yield", "extension")
MAX_STEPS = 10**7


@dataclass(frozen=True)
class Options:
    """Settings of the stability scene (all settable with --set name=value)."""

    case: str = setting("relaxation", "what the sample does", choices=CASES)
    integrator: str = setting("be", "time integrator (be: L-stable and monotone, safe for any dt)",
                              choices=("be", "cn", "bdf2"))
    t_end: float = setting(0.05, "end time [s]", 0.0, 1e9, lo_open=True)
    dt: float = setting(1e-3, "time step [s] (tau_T = 1e-3 s at the default density)", 0.0, 1e9,
                        lo_open=True)
    density: float = setting(0.0, "density [kg/m^3]; 0: rho_ref (checked: rho_bar < density < rho_cp)",
                             0.0, 1e5)
    pressure: float = setting(1e4, "isotropic elastic prestress P_Delta [Pa]", 0.0, 1e9, lo_open=True)
    T0: float = setting(1.0, "initial T_g [-] (relaxation)", 0.0, 1e6)
    T_a: float = setting(0.0, "ambient T_g [-]; 0 is the elastic limit", 0.0, 1e6)
    u0: float = setting(1e-4, "initial shear strain u*_xy (relaxation)", -1e-1, 1e-1)
    shear_rate: float = setting(0.1, "simple-shear rate gamma_dot [1/s] (yield)", 0.0, 1e6)
    extension_rate: float = setting(0.1, "extension rate v_xx [1/s] (extension)", 0.0, 1e6)
    cells: int = setting(1, "cells of the built-in unit interval", 1, 100000)
    mesh: str = setting("", "gmsh .msh file to run on instead of the unit interval")
    bound_T: bool = setting(True, "keep T_g >= 0 by SNES variable bounds (vinewtonrsls)",
                            choices=(True, False))
    on_yield: str = setting("continue", "what to do when the Coulomb yield is crossed",
                            choices=("continue", "stop"))
    on_contact_loss: str = setting("continue", "what to do when Delta <= 0 somewhere",
                                   choices=("continue", "stop"))
    output_every: int = setting(1, "write XDMF fields every N steps", 1, 10**9)

    def __post_init__(self) -> None:
        check_all(self)
        if self.dt > self.t_end:
            raise ParameterError(f"'dt' = {self.dt!r} s exceeds t_end = {self.t_end!r} s "
                                 f"(allowed: 0 < dt <= t_end)")
        if self.t_end / self.dt > MAX_STEPS:
            raise ParameterError(f"'dt' = {self.dt!r} s needs {self.t_end / self.dt:.3g} steps to reach "
                                 f"t_end = {self.t_end!r} s (allowed: t_end/dt <= {MAX_STEPS:.0e})")
        if self.mesh:
            check_mesh_file(self.mesh, "mesh")


def check(p: Parameters, opts: Options) -> str | None:
    """Input checks that need the material: the density range; a warning text below rho_lp."""
    return check_density(density(p, opts), p, "density")


def density(p: Parameters, opts: Options) -> float:
    """The sample's density: the option, or rho_ref when it is 0."""
    return opts.density or p.rho_ref


# ----- closed forms (plain floats, independent of the solver) -----

def relaxation_closed_form(t: np.ndarray, T0: float, u0: float, T_a: float, rho: float,
                           p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """T_g(t) and u*(t) at rest: rho b y' = -y (gamma1 y + c), y = T - T_a, c = 2 gamma1 T_a + gamma0."""
    t = np.asarray(t, dtype=float)
    rb = rho * th.b(rho, p)
    g1 = p.gamma1 * ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** p.n_gamma1
    g0 = p.gamma0 * ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** p.n_gamma0
    y0, c = T0 - T_a, 2 * g1 * T_a + g0
    k = c / rb
    growth = -np.expm1(-k * t) / c if c > 0 else t / rb       # (1 - e^(-kt))/c, its c -> 0 limit
    y = y0 * np.exp(-k * t) / (1 + g1 * y0 * growth)
    integral_y = rb / g1 * np.log1p(g1 * y0 * growth)          # int_0^t y dt
    u = u0 * np.exp(-th.lam(rho, p) * (T_a * t + integral_y))
    return T_a + y, u


def yield_time(u_s0: float, v_s: float, Delta0: float, T: float, rho: float, p: Parameters) -> float:
    """When u_s = u_s0 + (1 - alpha) v_s t reaches sqrt(2B/A) Delta0 (no relaxation, T = 0)."""
    return (math.sqrt(2 * p.B_over_A) * Delta0 - u_s0) / ((1 - th.alpha(T, rho, p)) * v_s)


# ----- the model -----

def build_model(mesh, p: Parameters, opts: Options, integrator: str | None = None) -> GSHModel:
    """The homogeneous model of the chosen case."""
    rho = density(p, opts)
    Delta0 = th.isotropic_compression(opts.pressure, rho, p)
    if opts.case == "relaxation":
        fields, terms = Fields(shear=("xy",), temperature=True), frozenset({"shear_relaxation"})
        L = np.zeros((3, 3))
    elif opts.case == "yield":
        fields, terms = Fields(shear=("xy",)), frozenset({"softening", "shear_relaxation"})
        L = np.zeros((3, 3))
        L[0, 1] = opts.shear_rate
    else:
        fields, terms = Fields(compression=True), frozenset()
        L = np.diag([opts.extension_rate, 0.0, 0.0])
    u0 = opts.u0 if opts.case == "relaxation" else 0.0
    spec = ModelSpec(mesh=mesh, fields=fields, terms=terms, params=p, rho0=rho, Delta0=Delta0,
                     T_a=opts.T_a, T0=opts.T0, degree=1, velocity_gradient=lambda t: L,
                     shear0=lambda x: np.full(x.shape[1], u0))
    s = scheme(integrator or opts.integrator)
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


def make_mesh(opts: Options, comm: MPI.Comm):
    """The unit interval of opts.cells cells, or the gmsh file opts.mesh."""
    return read_mesh(opts.mesh, comm) if opts.mesh else create_unit_interval(comm, opts.cells)


def mean(expr, mesh):
    """The volume average of a UFL expression, summed over ranks."""
    volume = integral(ufl.as_ufl(1.0), mesh)()
    f = integral(expr, mesh)
    return lambda: f() / volume


def run(opts: Options, p: Parameters, out_dir: Path, log=print) -> dict:
    """Run the case, watch it with diagnostics.StateMonitor, compare with the closed forms."""
    warning = check(p, opts)
    if warning:
        log(f"stability: warning: {warning}")
    comm = MPI.COMM_WORLD
    mesh = make_mesh(opts, comm)
    model = build_model(mesh, p, opts)
    model.initial_state()
    rho = density(p, opts)
    free = None if opts.bound_T else {"snes_type": "newtonls"}      # newtonls: no bound, also by default
    stepper = TimeStepper(model, scheme(opts.integrator), solver_options=free, print_fn=log)
    bounded = opts.bound_T and bound_temperature(stepper.solver, model)
    monitor = StateMonitor(model, on_yield=opts.on_yield, on_contact_loss=opts.on_contact_loss,
                           hessian=True, log=log)
    st = model.state(model.w)
    probes = {"T_g": mean(st.T, mesh), "u_s": mean(mat.norm(st.ustar), mesh), "Delta": mean(st.Delta, mesh),
              "P": mean(mat.elastic_pressure(st.u, st.rho, p), mesh),
              "u_xy": mean(st.shear[0] if st.shear else ufl.as_ufl(0.0), mesh)}
    series = TimeSeries(out_dir / "history.csv", ["t"] + list(probes), comm)
    monitor.evaluate()
    fields = dict(monitor.fields())
    if model.spec.fields.temperature:
        fields["T_g"] = (st.T, "DG0")
    if model.spec.fields.shear:
        fields["u_s"] = (mat.norm(st.ustar), "DG0")
    writer = FieldWriter(mesh, out_dir, fields)
    rows, written = [], [None]

    def write(t: float) -> None:
        if written[0] != t:
            writer.write(t)
            written[0] = t

    def record(t: float, step: int) -> None:
        monitor.check(t)
        values = [f() for f in probes.values()]
        rows.append([t] + values)
        series.append([t] + values)
        if step % opts.output_every == 0:
            write(t)
    record(0.0, 0)
    log(f"stability: case '{opts.case}', {opts.integrator}, dt = {opts.dt:.3g} s "
        f"(dt/tau_T = {opts.dt / th.tau_T(rho, p):.3g}), T_g >= 0 bound {'on' if bounded else 'off'}")
    result = dict(case=opts.case, tau_T=th.tau_T(rho, p), T_bound=bool(bounded))
    try:
        stepper.run(opts.t_end, opts.dt, on_step=record)
    except StepFailure:
        write(stepper.t)                      # the last good state (the stepper restored it)
        result.update(monitor.summary())
        _plot(np.array(rows), opts, p, rho, out_dir)
        raise
    data = np.array(rows)
    result.update(monitor.summary(), steps=stepper.stats.steps, snes_its=stepper.stats.snes_its,
                  rejected=stepper.stats.rejected)
    result.update(_compare(data, opts, p, rho, model))
    for key, value in result.items():
        if key.endswith("error") or key.endswith("theory"):
            log(f"  {key} = {value:.4g}")
    _plot(data, opts, p, rho, out_dir)
    result["fields"] = [pth.name for pth in writer.paths()]
    return result


def _compare(data: np.ndarray, opts: Options, p: Parameters, rho: float, model: GSHModel) -> dict:
    t = data[:, 0]
    if opts.case == "relaxation":
        T, u = relaxation_closed_form(t, opts.T0, opts.u0, opts.T_a, rho, p)
        u_num = data[:, 5]
        return dict(T_min=float(data[:, 1].min()),
                    T_monotone=bool(np.all(np.diff(data[:, 1]) * np.sign(opts.T_a - opts.T0) >= 0)),
                    T_rel_error=float(np.max(np.abs(data[:, 1] - T)) / max(opts.T0, opts.T_a)),
                    u_rel_error=float(np.max(np.abs(u_num - u)) / abs(opts.u0 or 1.0)),
                    u_min_over_u0=float(np.min(u_num / opts.u0)) if opts.u0 else 0.0,
                    u_sign_changes=int(np.count_nonzero(np.diff(np.sign(u_num)))))
    Delta0 = model.spec.Delta0
    if opts.case == "yield":
        if opts.T_a > 0 or opts.shear_rate == 0:       # u_s = v_s t only without relaxation
            return {}
        v_s = opts.shear_rate / math.sqrt(2.0)
        return dict(yield_time_theory=yield_time(0.0, v_s, Delta0, opts.T_a, rho, p))
    return dict(contact_loss_time_theory=Delta0 / opts.extension_rate) if opts.extension_rate else {}


def _plot(data: np.ndarray, opts: Options, p: Parameters, rho: float, out_dir: Path) -> None:
    """History of T_g and u_s (relaxation, with the closed form) or of u_s/Delta and P."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if MPI.COMM_WORLD.rank != 0 or data.size == 0:
        return
    t = data[:, 0]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    if opts.case == "relaxation":
        tt = np.linspace(0, t[-1], 400)
        T, u = relaxation_closed_form(tt, opts.T0, opts.u0, opts.T_a, rho, p)
        axes[0].plot(tt, T, "k-", lw=1, label="closed form")
        axes[0].plot(t, data[:, 1], "o", mfc="none", label=f"GSH, {opts.integrator}")
        axes[0].set(xlabel="t [s]", ylabel="T_g [-]", title="granular temperature")
        axes[1].plot(tt, u, "k-", lw=1, label="closed form")
        axes[1].plot(t, data[:, 5], "o", mfc="none", label=f"GSH, {opts.integrator}")
        axes[1].set(xlabel="t [s]", ylabel="u*_xy", title="shear strain relaxing at lambda T_g")
    else:
        axes[0].plot(t, data[:, 2] / np.maximum(np.abs(data[:, 3]), 1e-300), "o-", ms=3)
        axes[0].axhline(math.sqrt(2 * p.B_over_A), color="k", ls="--", label="sqrt(2B/A): yield")
        axes[0].set(xlabel="t [s]", ylabel="u_s/Delta", title="distance to the Coulomb yield")
        axes[1].plot(t, data[:, 4], "o-", ms=3)
        axes[1].set(xlabel="t [s]", ylabel="P_Delta [Pa]", title="elastic pressure")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.savefig(out_dir / "stability.png", dpi=110)
    plt.close(fig)
