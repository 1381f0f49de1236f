"""Telegraph scene: shear waves in a granular medium held at an ambient granular temperature.

GSH predicts (paper eq. ew4) that a shear perturbation obeys
    (d_t^2 + lambda T_g d_t) u = c^2 d_x^2 u,   c = (1 - alpha(T_g)) c_qs,
so that modes exp(i q x - i omega t) satisfy c^2 q^2 = omega^2 + i omega lambda T_g.

The scene solves the GSH equations, not this equation: momentum with the stress
sigma = (1 - alpha) pi, pi = -dw/du from the energy, and the shear-strain relaxation
d_t u* = (1 - alpha) v* - lambda T_g u*, on a gmsh interval with v_y = 0 at both ends.
As in the paper's derivation of ew4, the compression Delta (the isotropic prestress),
T_g = T_a and rho are held fixed and the alpha1 and viscous stresses are left out.
Fields solved: v_y (P_k) and u*_xy (DG_(k-1)).

A standing mode u*_xy ~ cos(q x) is excited for several q at once; the modal amplitude
a(t) = int u*_xy cos(q x) dx is sampled every step and its complex frequencies are
found by a linear-prediction (Prony) fit; they are compared with the roots above.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

import geometry
from .. import theory as th
from ..material import elastic_energy
from ..model import Fields, GSHModel, ModelSpec, VelocityBC
from ..output import FieldWriter, integral, write_table
from ..params import Parameters
from ..timeint import StepFailure, TimeStepper, scheme
from ..validation import ParameterError, check_all, setting

SUMMARY = "shear waves at ambient T_g against the telegraph dispersion c^2 q^2 = omega^2 + i omega lambda T_g"
FIELDS = Fields(velocity=("y",), shear=("xy",))
TERMS = frozenset({"softening", "shear_relaxation"})


@dataclass(frozen=True)
class Options:
    """Settings of the telegraph scene (all settable with --set name=value)."""

    length: float = setting(1.0, "domain length L [m]; modes q = m pi / L", 0.0, lo_open=True)
    cells: int = setting(48, "cells of the gmsh interval", 2, 100000)
    degree: int = setting(2, "velocity degree k (strain DG k-1)", 1, 4)
    integrator: str = setting("bdf2", "time integrator", choices=("be", "cn", "bdf2"))
    steps_per_period: float = setting(600.0, "time steps per 2 pi / |omega| of the fastest measured root",
                                      10.0, 1e6)
    pressure: float = setting(5e4, "isotropic elastic prestress P_Delta [Pa]", 0.0, 1e8, lo_open=True)
    temperatures: str = setting("1e-6,1e-3,1e-2,2e-2,0.2",
                                "comma-separated ambient T_a [-]: underdamped to diffusive")
    modes: str = setting("1,2,3", "comma-separated mode numbers m (q = m pi / L)")
    amplitude: float = setting(1e-9, "initial shear strain amplitude per mode", 0.0, 1e-6, lo_open=True)
    periods: float = setting(1.5, "run length in periods (or e-folding times x 2 pi) of the slowest root",
                             0.5, 100.0)
    pulse: bool = setting(True, "also run a travelling pulse and measure its speed and decay length",
                          choices=(True, False))
    pulse_steps: float = setting(100.0, "time steps per period 2 pi width/c of the pulse", 10.0, 1e6)
    pulse_T_a: float = setting(3e-3, "ambient T_a of the pulse run", 0.0, 1.0)
    output_every: int = setting(25, "write XDMF fields of the pulse run every N steps", 1, 10**9)
    self_heating: bool = setting(True, "also solve the T_g balance: a strong wave heats the medium and "
                                 "its damping grows", choices=(True, False))
    study: bool = setting(False, "full work-precision study: be, cn, bdf2 x P1, P2, P3", choices=(True, False))
    study_levels: int = setting(5, "time refinements of the study beyond the first three (dt halved each)",
                                0, 10)

    def __post_init__(self) -> None:
        check_all(self)
        for name in ("temperatures", "modes"):
            try:
                values = self.list(name)
            except ValueError:
                raise ParameterError(f"'{name}' = {getattr(self, name)!r} must be a comma-separated "
                                     f"list of numbers") from None
            if not values or any(not np.isfinite(v) or v < 0 for v in values):
                raise ParameterError(f"'{name}' = {getattr(self, name)!r}: every entry must be finite "
                                     f"and >= 0")
        if any(m < 1 or m != int(m) for m in self.list("modes")):
            raise ParameterError(f"'modes' = {self.modes!r}: allowed whole numbers m >= 1")

    def list(self, name: str) -> list[float]:
        """A comma-separated option as a list of floats."""
        return [float(v) for v in getattr(self, name).split(",") if v.strip()]


# ----- what the theory says and what can be measured -----

@dataclass(frozen=True)
class Plan:
    """Which roots of one mode are measured, and how many exponentials the signal holds."""

    q: float
    roots: np.ndarray        # theory roots measured
    n_exp: int               # exponentials fitted (2: both roots resolved; 1: fast root stiff)
    skip_time: float         # time after which the signal holds n_exp exponentials


def plan_mode(q: float, Delta0: float, T_a: float, rho: float, p: Parameters) -> Plan:
    """Underdamped: the pair +-Re - i lambda T/2. Overdamped: both decay rates, or the slow one if stiff."""
    roots = th.telegraph_roots(q, Delta0, T_a, rho, p)
    if abs(roots[0].real) > 1e-12 * abs(roots[0]):
        return Plan(q, roots[:1], 2, 0.0)
    slow, fast = sorted(roots, key=abs)
    if abs(fast) <= 30 * abs(slow):
        return Plan(q, np.array([slow, fast]), 2, 0.0)
    return Plan(q, np.array([slow]), 1, 40.0 / abs(fast))


def fit_exponentials(a: np.ndarray, dt: float, n_exp: int, stride: int = 1) -> np.ndarray:
    """Complex frequencies omega of a(t_n) = sum_k C_k exp(-i omega_k t_n), by linear prediction.

    The prediction a_(n+2s) = c1 a_(n+s) + c2 a_n uses every shift n with lag s = stride: a lag
    with |omega| s dt ~ 0.3 keeps z = exp(-i omega s dt) away from 1, where the roots of the
    prediction polynomial are ill-conditioned, while every sample still enters the fit.
    """
    s = stride
    if n_exp == 1:
        z = np.array([np.dot(a[s:], a[:-s]) / np.dot(a[:-s], a[:-s])])
    else:
        A = np.column_stack([a[s:-s], a[:-2 * s]])
        c1, c2 = np.linalg.lstsq(A, a[2 * s:], rcond=None)[0]
        z = np.roots([1.0, -c1, -c2])
    return 1j * np.log(z.astype(complex)) / (s * dt)


def match(measured: np.ndarray, theory: np.ndarray) -> list[tuple[complex, complex]]:
    """Pair each theory root with the nearest measured root (for underdamped modes: Re omega > 0)."""
    return [(t, min(measured, key=lambda m: abs(m - t))) for t in theory]


# ----- the model -----

def build_model(mesh, facet_tags, opts: Options, p: Parameters, Delta0: float, integrator: str,
                shear0) -> GSHModel:
    """The GSH model of this scene: v_y and u*_xy solved, Delta, T_g, rho held."""
    spec = ModelSpec(
        mesh=mesh, facet_tags=facet_tags, fields=FIELDS, terms=TERMS, params=p,
        rho0=p.rho_ref, Delta0=Delta0, T_a=1.0, degree=opts.degree, shear0=shear0,
        velocity_bcs=[VelocityBC("y", geometry.BOUNDARY["left"]), VelocityBC("y", geometry.BOUNDARY["right"])])
    s = scheme(integrator)
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


def measure_modes(opts: Options, p: Parameters, log=print, comm: MPI.Comm = MPI.COMM_WORLD,
                  out_dir=None) -> list[dict]:
    """Run every T_a with all modes superposed, fit the modal amplitudes, compare with the roots.

    With out_dir, the amplitude series of each T_a go to amplitudes_T_a=<value>.csv.
    """
    rho = p.rho_ref
    Delta0 = th.isotropic_compression(opts.pressure, rho, p)
    mesh, _, facets = geometry.interval(comm, opts.length, opts.cells)
    qs = [m * np.pi / opts.length for m in opts.list("modes")]
    eps = opts.amplitude
    model = build_model(mesh, facets, opts, p, Delta0, opts.integrator,
                        lambda x: eps * np.sum([np.cos(q * x[0]) for q in qs], axis=0))
    stepper = TimeStepper(model, scheme(opts.integrator))
    x = ufl.SpatialCoordinate(mesh)
    s_xy = ufl.split(model.w)[model.block("strain")]
    amplitude = [integral(s_xy * ufl.cos(q * x[0]), mesh) for q in qs]
    results = []
    for T_a in opts.list("temperatures"):
        model.T_held.value = T_a
        model.T_ambient.value = T_a
        plans = [plan_mode(q, Delta0, T_a, rho, p) for q in qs]
        fastest = max(abs(r) for pl in plans for r in pl.roots)
        slowest = min(abs(r) for pl in plans for r in pl.roots)
        dt = 2 * np.pi / (opts.steps_per_period * fastest)
        n_steps = int(np.ceil(max(pl.skip_time for pl in plans) / dt
                              + opts.periods * 2 * np.pi / (slowest * dt)))
        model.initial_state()
        stepper.reset()
        samples = [[a()] for a in amplitude]

        def record(t: float, step: int, samples: list = samples) -> None:
            for a, store in zip(amplitude, samples):
                store.append(a())
        t0 = time.perf_counter()
        stepper.run(n_steps * dt, dt, on_step=record)
        wall = time.perf_counter() - t0
        if stepper.stats.steps != n_steps:          # the fit needs equal steps
            raise StepFailure(f"telegraph run at T_a = {T_a:g} took {stepper.stats.steps} steps, "
                              f"not the {n_steps} equal steps its frequency fit needs")
        for pl, series in zip(plans, samples):
            start = int(np.ceil(pl.skip_time / dt)) + (10 if stepper.scheme.name == "bdf2" else 0)
            stride = max(1, int(0.3 / (max(abs(pl.roots)) * dt)))
            measured = fit_exponentials(np.array(series[start:]), dt, pl.n_exp, stride)
            for omega_t, omega_m in match(measured, pl.roots):
                results.append(dict(
                    T_a=T_a, q=pl.q, omega_theory=[omega_t.real, omega_t.imag],
                    omega_measured=[omega_m.real, omega_m.imag],
                    rel_error=abs(omega_m - omega_t) / abs(omega_t),
                    regime=regime(omega_t), c=th.telegraph_speed(Delta0, T_a, rho, p),
                    steps=stepper.stats.steps, dt=dt, wall_time_s=wall))
        if out_dir is not None:
            write_table(out_dir / f"amplitudes_T_a={T_a:g}.csv", ["t"] + [f"a(q={q:.6g})" for q in qs],
                        zip(dt * np.arange(n_steps + 1), *samples), comm)
        log(f"  T_a = {T_a:8.2e}: {stepper.stats.steps:6d} steps of {dt:.2e} s in {wall:5.2f} s")
    return results


def regime(omega: complex) -> str:
    """'propagating' for Re omega != 0, else 'diffusive' (slow) or 'damped' (fast) overdamped root."""
    return "propagating" if abs(omega.real) > 1e-12 * abs(omega) else "overdamped"


def travelling_pulse(opts: Options, p: Parameters, out_dir, log=print, comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """A Gaussian shear pulse running right: measured speed and decay length against c and 2c/(lambda T_a)."""
    rho, T_a = p.rho_ref, opts.pulse_T_a
    Delta0 = th.isotropic_compression(opts.pressure, rho, p)
    length, width, x0 = 2.0, 0.02, 0.3
    cells = max(opts.cells, 16) * 16
    mesh, _, facets = geometry.interval(comm, length, cells)
    c = th.telegraph_speed(Delta0, T_a, rho, p)
    a = th.alpha(T_a, rho, p)
    eps = opts.amplitude

    def shape(x):
        return eps * np.exp(-((x[0] - x0) / width) ** 2)
    # Crank-Nicolson: the pulse is not stiff (lambda T_a dt << 1) and CN does not damp its short
    # wavelengths, which BDF2 would, shortening the measured decay length.
    model = build_model(mesh, facets, opts, p, Delta0, "cn", shape)
    model.T_held.value = T_a
    model.T_ambient.value = T_a
    model.initial_state()
    # right-running wave of the undamped equations: v_y = -sqrt(2) c u*_xy / (1 - alpha)
    model.w.sub(model.block("v")).interpolate(lambda x: -np.sqrt(2) * c / (1 - a) * shape(x))
    model.w.x.scatter_forward()
    model.w1.x.array[:] = model.w.x.array
    model.w2.x.array[:] = model.w.x.array
    stepper = TimeStepper(model, scheme("cn"))
    s_xy = ufl.split(model.w)[model.block("strain")]
    v_y = ufl.split(model.w)[model.block("v")]
    writer = FieldWriter(mesh, out_dir, {
        "v": (ufl.as_vector([0, v_y, 0]), "P1"),
        "u_s": (abs(s_xy), "DG0"),
        "sigma_s": (ufl.sqrt(ufl.inner(ufl.dev(model.total_stress(model.state(model.w))),
                                       ufl.dev(model.total_stress(model.state(model.w))))), "DG0")})
    V0, dofs0 = model.W.sub(model.block("strain")).collapse()
    n_owned = V0.dofmap.index_map.size_local
    dof_x = V0.tabulate_dof_coordinates()[:n_owned, 0]
    times, centres, peaks = [], [], []

    def observe(t: float, step: int) -> None:
        """The pulse's peak |u*_xy| and where it is (the wake behind it is left out)."""
        vals = np.abs(model.w.x.array[dofs0][:n_owned])
        i = int(np.argmax(vals)) if vals.size else 0
        local = (vals[i], dof_x[i]) if vals.size else (-1.0, 0.0)
        value, where = max(comm.allgather(local))
        times.append(t)
        centres.append(where)
        peaks.append(value)
        if step % opts.output_every == 0:
            writer.write(t)
    dt = 2 * np.pi / (opts.pulse_steps * c / width)
    t_end = (length - 2 * x0) / c
    writer.write(0.0)
    observe(0.0, 1)
    t0 = time.perf_counter()
    stepper.run(t_end, dt, on_step=observe)
    wall = time.perf_counter() - t0
    times, centres, peaks = map(np.array, (times, centres, peaks))
    write_table(out_dir / "pulse_track.csv", ["t", "peak_position", "peak_u*_xy"], zip(times, centres, peaks), comm)
    keep = times > 0.2 * t_end                       # after the start-up transient
    speed = np.polyfit(times[keep], centres[keep], 1)[0]
    decay = -1.0 / np.polyfit(centres[keep], np.log(peaks[keep]), 1)[0] if T_a > 0 else np.inf
    decay_theory = 2 * c / (th.lam(rho, p) * T_a) if T_a > 0 else np.inf
    log(f"  pulse: speed {speed:.3f} m/s (c = {c:.3f}), decay length {decay:.4f} m "
        f"(2c/(lambda T_a) = {decay_theory:.4f} m), {stepper.stats.steps} steps in {wall:.2f} s")
    return dict(T_a=T_a, speed_measured=speed, speed_theory=c, speed_rel_error=abs(speed - c) / c,
                decay_length_measured=decay, decay_length_theory=decay_theory,
                decay_rel_error=abs(decay - decay_theory) / decay_theory if T_a > 0 else 0.0,
                steps=stepper.stats.steps, wall_time_s=wall, fields=[str(pth.name) for pth in writer.paths()])


# ----- error against run time -----

def work_precision(opts: Options, p: Parameters, integrators: tuple[str, ...], degrees: tuple[int, ...],
                   cells: tuple[int, ...], steps: tuple[float, ...], log=print) -> list[dict]:
    """Error of one underdamped mode (q = 2 pi/L, T_a = 1e-3) against wall time on a grid of h and dt."""
    rows = []
    for integrator in integrators:
        for degree in degrees:
            for n in cells:
                for spp in steps:
                    o = dataclasses.replace(opts, temperatures="1e-3", modes="2", degree=degree,
                                            integrator=integrator, cells=n, steps_per_period=spp,
                                            periods=2.0)
                    (r,) = measure_modes(o, p, log=lambda *a: None)
                    rows.append(dict(integrator=integrator, degree=degree, h=opts.length / n, dt=r["dt"],
                                     error=r["rel_error"], wall_time_s=r["wall_time_s"]))
            best = min(r["error"] for r in rows[-len(cells) * len(steps):])
            log(f"  work-precision {integrator:4s} P{degree}: smallest error {best:.1e}")
    return rows


def pareto(rows: list[dict]) -> list[dict]:
    """The runs that no other run beats in both error and wall time, by increasing time."""
    front, best = [], np.inf
    for r in sorted(rows, key=lambda r: r["wall_time_s"]):
        if r["error"] < best:
            front.append(r)
            best = r["error"]
    return front


def fastest_to(rows: list[dict], target: float) -> dict | None:
    """The quickest run whose error is at most target."""
    hits = [r for r in rows if r["error"] <= target]
    return min(hits, key=lambda r: r["wall_time_s"]) if hits else None


# ----- pictures -----

def plot_dispersion(modes: list[dict], opts: Options, p: Parameters, path) -> None:
    """Re and Im omega against T_a: theory curves for each q, measured points on them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    Delta0 = th.isotropic_compression(opts.pressure, p.rho_ref, p)
    temps = np.array(opts.list("temperatures"))
    grid = np.geomspace(max(temps.min(), 1e-8) / 3, temps.max() * 3, 400)
    fig, (ax_re, ax_im) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for k, q in enumerate(sorted({r["q"] for r in modes})):
        roots = np.array([th.telegraph_roots(q, Delta0, T, p.rho_ref, p) for T in grid])
        color = f"C{k}"
        for j in range(2):
            ax_re.plot(grid, np.abs(roots[:, j].real), color=color, lw=1, label=f"q = {q:.3g} 1/m" if j == 0 else None)
            ax_im.plot(grid, -roots[:, j].imag, color=color, lw=1, ls="-" if j == 0 else "--")
        pts = [r for r in modes if r["q"] == q]
        ax_re.plot([r["T_a"] for r in pts], [abs(r["omega_measured"][0]) for r in pts], "o", color=color, mfc="none")
        ax_im.plot([r["T_a"] for r in pts], [-r["omega_measured"][1] for r in pts], "o", color=color, mfc="none")
    ax_re.set(xscale="log", xlabel="ambient granular temperature T_a [-]", ylabel="Re omega [1/s]",
              title="frequency: lines theory, circles GSH run")
    ax_im.set(xscale="log", yscale="log", xlabel="ambient granular temperature T_a [-]",
              ylabel="-Im omega [1/s]", title="damping (dashed: second overdamped root)")
    ax_re.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_work_precision(rows: list[dict], path) -> None:
    """Relative error of omega against wall time: each configuration's best runs (Pareto front)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for key in sorted({(r["integrator"], r["degree"]) for r in rows}):
        mine = [r for r in rows if (r["integrator"], r["degree"]) == key]
        ax.loglog([r["wall_time_s"] for r in mine], [r["error"] for r in mine], ".", alpha=0.25,
                  color=f"C{len(ax.lines) // 2}")
        front = pareto(mine)
        ax.loglog([r["wall_time_s"] for r in front], [r["error"] for r in front], "o-",
                  color=ax.lines[-1].get_color(), label=f"{key[0]}, P{key[1]}/DG{key[1] - 1}")
    ax.set(xlabel="wall time of the time stepping [s]", ylabel="relative error in omega",
           title="telegraph mode q = 2 pi/L, T_a = 1e-3")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(modes: list[dict]) -> str:
    """The printed comparison of measured and theoretical omega."""
    lines = [f"{'T_a [-]':>13} {'q [1/m]':>8} {'regime':>12} {'omega theory [1/s]':>26} "
             f"{'omega measured [1/s]':>26} {'rel. error':>10}"]
    for r in modes:
        wt, wm = complex(*r["omega_theory"]), complex(*r["omega_measured"])
        lines.append(f"{r['T_a']:13.3g} {r['q']:8.4g} {r['regime']:>12} {wt.real:12.5f}{wt.imag:+12.5f}i "
                     f"{wm.real:12.5f}{wm.imag:+12.5f}i {r['rel_error']:10.2e}")
    return "\n".join(lines)


def run(opts: Options, p: Parameters, out_dir, log=print) -> dict:
    """The scene: dispersion sweep, travelling pulse, work-precision study; plots and summary data."""
    log("telegraph: standing shear modes at ambient T_g, GSH against c^2 q^2 = omega^2 + i omega lambda T_a")
    modes = measure_modes(opts, p, log, out_dir=out_dir)
    max_err = max(r["rel_error"] for r in modes)
    log(table(modes))
    log(f"max_rel_error = {max_err:.2e}")
    plot_dispersion(modes, opts, p, out_dir / "dispersion.png")
    result = dict(modes=modes, max_rel_error=max_err)
    if opts.pulse:
        result["pulse"] = travelling_pulse(opts, p, out_dir, log)
    if opts.self_heating:
        result.update(self_heating(opts, p, out_dir, log))
    steps = tuple(25.0 * 2**i for i in range(opts.study_levels + 3))
    if opts.study:
        rows = work_precision(opts, p, ("be", "cn", "bdf2"), (1, 2, 3), (4, 8, 16, 32), steps, log)
    else:
        rows = work_precision(opts, p, (opts.integrator,), (opts.degree,), (8, 16), steps[1::2], log)
    plot_work_precision(rows, out_dir / "work_precision.png")
    for target in (1e-3, 1e-4, 1e-5, 1e-6):
        best = fastest_to(rows, target)
        log(f"  fastest to error {target:.0e}: " + (f"{best['integrator']} P{best['degree']}, h = {best['h']:.3g} m, "
            f"dt = {best['dt']:.2e} s, {best['wall_time_s']:.3f} s" if best else "none of the runs"))
    result["work_precision"] = rows
    return result


# ----- a wave that heats the medium by its own shear rate -----

def self_heating(opts: Options, p: Parameters, out_dir, log=print, comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """Standing mode q = pi/L with the T_g balance solved: damping grows with the wave's amplitude.

    With T_g solved (heated by eta1 v_s^2, 2c-4) the mode's energy E = int rho v^2/2 + w - w0 obeys
    dE/dt = -D, D = int eta_g v*:v* - lambda T_g pi:u*, exactly in the semi-discrete Galerkin system
    (the (1 - alpha) couplings cancel point by point); Crank-Nicolson keeps it to O(dt^2).
    """
    rho, T_a = p.rho_ref, p.T_alpha
    Delta0 = th.isotropic_compression(opts.pressure, rho, p)
    mesh, _, facets = geometry.interval(comm, opts.length, opts.cells)
    q = np.pi / opts.length
    spec = ModelSpec(mesh=mesh, facet_tags=facets, fields=Fields(velocity=("y",), shear=("xy",), temperature=True),
                     terms=TERMS | {"viscosity"}, params=p, rho0=rho, Delta0=Delta0, T_a=T_a,
                     degree=opts.degree, shear0=lambda x: amplitude * np.cos(q * x[0]),
                     velocity_bcs=[VelocityBC("y", geometry.BOUNDARY["left"]),
                                   VelocityBC("y", geometry.BOUNDARY["right"])])
    cn = scheme("cn")
    model = GSHModel(spec, cn.uses_old_flux, cn.uses_history)
    stepper = TimeStepper(model, cn)
    st = model.state(model.w)
    u0 = -model.Delta_held / 3 * ufl.Identity(3)          # a Constant: UFL folds no 0/0 from it
    energy = integral(rho * st.v[1] ** 2 / 2 + elastic_energy(st.u, rho, p) - elastic_energy(u0, rho, p), mesh)
    vstar = ufl.dev(ufl.sym(st.L))
    dissipation = integral(p.eta1 * st.T * ufl.inner(vstar, vstar)
                           - th.lam(rho, p) * st.T * ufl.inner(model.elastic_stress(st), st.ustar), mesh)
    T_max = integral(st.T, mesh)
    c = th.telegraph_speed(Delta0, T_a, rho, p)
    omega = c * q
    dt = 2 * np.pi / (omega * opts.steps_per_period / 3)
    n_steps = int(2 * opts.steps_per_period / 3)          # two periods
    rows, curves = [], []
    for amplitude in (1e-6, 1e-4, 3e-4, 1e-3):         # u_s/Delta0 up to 1.1, inside yield (1.83)
        model.initial_state()                          # shear0 reads the loop's amplitude
        stepper.reset()
        E, D, Tm = [energy()], [dissipation()], [T_max() / opts.length]

        def observe(t: float, step: int, E=E, D=D, Tm=Tm) -> None:
            E.append(energy())
            D.append(dissipation())
            Tm.append(T_max() / opts.length)
        stepper.run(n_steps * dt, dt, on_step=observe)
        E, D = np.array(E), np.array(D)
        lost = E[0] - E[-1]
        balance = abs(lost - np.trapz(D, dx=dt)) / lost
        rate = np.log(E[0] / E[-1]) / (n_steps * dt)       # mean decay rate of the mode's energy
        rows.append(dict(amplitude=amplitude, energy_decay_rate=rate, linear_rate=th.lam(rho, p) * T_a,
                         mean_T_g=float(np.mean(Tm)), energy_balance_rel_error=balance,
                         snes_its=stepper.stats.snes_its, steps=stepper.stats.steps))
        curves.append((amplitude, dt * np.arange(len(E)), E / E[0]))
        log(f"  self-heating, strain amplitude {amplitude:.0e}: energy decays at {rate:9.3g} 1/s "
            f"(linear, T_g = T_a: {th.lam(rho, p) * T_a:.3g} 1/s), mean T_g {np.mean(Tm):.2e}, "
            f"energy balance to {balance:.1e}")
    _plot_self_heating(curves, rows, out_dir / "self_heating.png")
    return dict(self_heating=rows)


def _plot_self_heating(curves, rows, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for amplitude, t, e in curves:
        a.semilogy(t * 1e3, e, label=f"strain amplitude {amplitude:.0e}")
    a.set(xlabel="t [ms]", ylabel="E(t)/E(0)", title="mode energy with T_g solved")
    a.legend(fontsize=8)
    b.loglog([r["amplitude"] for r in rows], [r["energy_decay_rate"] for r in rows], "o-", label="GSH run")
    b.axhline(rows[0]["linear_rate"], color="k", ls="--", label="lambda T_a (T_g held at T_a)")
    b.set(xlabel="strain amplitude", ylabel="energy decay rate [1/s]", title="self-heating: damping grows")
    b.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
