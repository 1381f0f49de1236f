"""Waves scene: quasi-P and quasi-S speeds in a prestressed granular medium (stress-induced anisotropy).

At T_g = 0 (T_a = 0: every thermal term of model.py drops out) GSH is nonlinear
elasticity with the energy w ~ Delta^2.5 of 2b-2. Small waves about a homogeneous
prestrain u0 have c^2 = eigenvalues of the acoustic tensor K_imkl(u0) n_m n_l / rho
(paper, "Elastic Waves"; gsh_dolfinx/acoustics.py). Two independent calculations:

1. acoustic tensor: the UFL Hessian of the energy at u0, for directions n at 0..90
   degrees from the axis of a uniaxial prestress (axial stress sigma_a along the axis,
   lateral stress K0 sigma_a across it; u0 solved from pi(u0) = sigma by Newton);
2. transient: the full GSH model (v_x, v_y, v_z, all five u* components and Delta
   solved) on a gmsh interval along x, the prestress axis rotated by theta from x,
   v = 0 at both ends. A standing perturbation (v along a generic direction ~ sin(q x),
   strain along another ~ cos(q x)) is time-stepped with Crank-Nicolson. The modal
   velocity V(t) = int v sin(q x) dx (a 3-vector) obeys V_(n+1) + V_(n-1) = C V_n; the
   eigenvalues 2 cos(omega_CN dt) and eigenvectors of the fitted C give the speeds and
   polarisations, with CN's exactly known phase error undone, omega = (2/dt) tan(omega_CN dt/2),
   so what remains is the spatial error. No polarisation from step 1 enters the fit.

For an isotropic prestress the speeds c_P, c_S ~ sqrt(sqrt(Delta0)) ~ P^(1/6) follow.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ufl
from dolfinx.mesh import Mesh
from dolfinx.mesh import MeshTagsMetaClass as MeshTags
from mpi4py import MPI

import geometry

from .. import acoustics as ac
from .. import kinematics as kin
from .. import theory as th
from ..model import Fields, GSHModel, ModelSpec, VelocityBC
from ..output import FieldWriter, integral
from ..params import Parameters
from ..timeint import StepFailure, TimeStepper, scheme
from ..validation import ParameterError, check_all, setting

SUMMARY = "quasi-P and quasi-S speeds against direction under uniaxial prestress; c ~ P^(1/6) (isotropic)"
FIELDS = Fields(velocity=("x", "y", "z"), shear=tuple(kin.SHEAR_BASIS), compression=True)
TERMS = frozenset()          # T_a = 0: softening, relaxation, viscosities and P_T all vanish
POLARISATIONS = ("quasi-P", "quasi-S fast", "quasi-S slow")


@dataclass(frozen=True)
class Options:
    """Settings of the waves scene (all settable with --set name=value)."""

    axial_stress: float = setting(1e5, "prestress along the axis sigma_a [Pa] (compression > 0)",
                                  0.0, 1e8, lo_open=True)
    lateral_ratio: float = setting(0.5, "lateral prestress over axial, K0 = sigma_l/sigma_a", 0.0, 20.0,
                                   lo_open=True)
    angles: str = setting("0,30,45,60,90", "comma-separated angles [deg] between axis and x of the "
                          "transient runs")
    length: float = setting(1.0, "interval length L [m]; mode q = pi/L", 0.0, lo_open=True)
    cells: int = setting(24, "cells of the gmsh interval", 2, 100000)
    degree: int = setting(2, "velocity degree k (strain DG k-1)", 1, 4)
    steps_per_period: float = setting(40.0, "time steps per period of the quasi-P mode", 8.0, 1e6)
    periods: float = setting(2.0, "run length in periods of the slowest mode", 0.5, 100.0)
    amplitude: float = setting(1e-8, "strain amplitude of the excited modes", 0.0, 1e-6, lo_open=True)
    pressure_min: float = setting(1e3, "smallest isotropic prestress P of the c(P) curve [Pa]", 0.0, 1e9,
                                  lo_open=True)
    pressure_max: float = setting(1e6, "largest isotropic prestress P of the c(P) curve [Pa]", 0.0, 1e9,
                                  lo_open=True)
    output_every: int = setting(4, "write XDMF fields every N steps", 1, 10**9)

    def __post_init__(self) -> None:
        check_all(self)
        try:
            values = self.angle_list()
        except ValueError:
            raise ParameterError(f"'angles' = {self.angles!r} must be a comma-separated list of numbers") from None
        if not values or any(not (0.0 <= a <= 90.0) for a in values):
            raise ParameterError(f"'angles' = {self.angles!r}: allowed 0 <= angle <= 90 (at least one)")
        if not self.pressure_max > self.pressure_min:
            raise ParameterError(f"'pressure_max' = {self.pressure_max!r} is out of range "
                                 f"(allowed: pressure_max > pressure_min = {self.pressure_min!r})")

    def angle_list(self) -> list[float]:
        """The transient angles as floats (degrees)."""
        return [float(v) for v in self.angles.split(",") if v.strip()]


# ----- the prestress -----

def uniaxial_prestrain(axis: np.ndarray, opts: Options, p: Parameters) -> np.ndarray:
    """Elastic strain of the uniaxial prestress (sigma_a along the axis, K0 sigma_a across); convex or error."""
    sigma = ac.axial_stress_tensor(axis, opts.axial_stress, opts.lateral_ratio * opts.axial_stress)
    outside = ParameterError(f"'lateral_ratio' = {opts.lateral_ratio!r} puts the prestress outside the "
                             f"Coulomb yield surface (no convex elastic state); allowed: closer to 1")
    try:
        u0 = ac.prestrain_for_stress(sigma, p.rho_ref, p)
    except ParameterError:
        raise outside from None
    if ac.convexity_margin(u0, p.rho_ref, p) <= 0:
        raise outside
    return u0


def axis_at(theta_deg: float) -> np.ndarray:
    """Prestress axis at angle theta from x, in the x-y plane (the wave runs along x)."""
    t = np.radians(theta_deg)
    return np.array([np.cos(t), np.sin(t), 0.0])


# ----- the transient run -----

def build_model(mesh: Mesh, facets: MeshTags, opts: Options, p: Parameters) -> GSHModel:
    """GSH at T_a = 0 with all velocity and strain components solved, v = 0 at both ends."""
    bcs = [VelocityBC(c, geometry.BOUNDARY[side]) for c in FIELDS.velocity for side in ("left", "right")]
    spec = ModelSpec(mesh=mesh, facet_tags=facets, fields=FIELDS, terms=TERMS, params=p, rho0=p.rho_ref,
                     Delta0=0.0, T_a=0.0, degree=opts.degree, velocity_bcs=bcs)
    s = scheme("cn")
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


# Directions of the initial velocity and strain perturbations: generic, so that no polarisation
# is assumed and every mode (also both of a degenerate quasi-S pair) is excited.
V_START = np.array([1.0, 0.7, 0.4])
U_START = np.array([0.3, -0.5, 0.8])


def set_prestrained_perturbation(model: GSHModel, u0: np.ndarray, q: float, eps: float, c_ref: float) -> None:
    """w = prestrain u0 + eps sym(d2 x) cos(q x), v = eps c_ref d1 sin(q x) (d1, d2: V_START, U_START)."""
    model.initial_state()

    def components(u: np.ndarray) -> np.ndarray:
        return np.append(kin.shear_components_of(u, FIELDS.shear), -np.trace(u))
    base = components(u0)
    du = components(0.5 * (np.outer(ac.unit(U_START), [1, 0, 0]) + np.outer([1, 0, 0], ac.unit(U_START))))
    model.w.sub(model.block("strain")).interpolate(
        lambda x: base[:, None] + eps * np.outer(du, np.cos(q * x[0])))
    model.w.sub(model.block("v")).interpolate(
        lambda x: eps * c_ref * np.outer(ac.unit(V_START), np.sin(q * x[0])))
    model.w.x.scatter_forward()
    model.w1.x.array[:] = model.w.x.array
    model.w2.x.array[:] = model.w.x.array


def one_step_map(V: np.ndarray) -> np.ndarray:
    """C with V_(n+1) + V_(n-1) = C V_n by least squares, for samples V (n, 3) of an undamped oscillator.

    Each mode of a linear undamped system advanced by a symmetric one-step scheme (CN) has
    V_(n+1) + V_(n-1) = 2 cos(omega_CN dt) V_n; so C = E diag(2 cos(omega_k dt)) E^-1 with the
    polarisations E as eigenvectors.
    """
    X, Y = V[1:-1], V[2:] + V[:-2]
    return np.linalg.lstsq(X, Y, rcond=None)[0].T


def speeds_from_samples(V: np.ndarray, dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Speeds (descending) and polarisations (columns) of the modes in samples V (n, 3) of the velocity."""
    lam, E = np.linalg.eig(one_step_map(V))
    omega_cn = np.arccos(np.clip(lam.real / 2, -1.0, 1.0)) / dt
    omega = 2 / dt * np.tan(omega_cn * dt / 2)       # undo CN's phase error exactly (linear system)
    order = np.argsort(omega)[::-1]
    E = E.real[:, order]
    return omega[order] / q, E / np.linalg.norm(E, axis=0)


def polarisation_error(measured: np.ndarray, speeds: np.ndarray, pol: np.ndarray) -> list[float]:
    """|e - Pi e| of each measured polarisation, Pi the projector on the acoustic eigenspace of its speed."""
    errors = []
    for k in range(3):
        same = np.abs(speeds - speeds[k]) <= 1e-9 * speeds[k]        # degenerate quasi-S pair
        Pi = pol[:, same] @ pol[:, same].T
        errors.append(float(np.linalg.norm(measured[:, k] - Pi @ measured[:, k])))
    return errors


def transient_speeds(theta_deg: float, opts: Options, p: Parameters, comm: MPI.Comm = MPI.COMM_WORLD,
                     out_dir: Path | None = None) -> dict:
    """Speeds and polarisations along x with the prestress axis at theta from x, by time stepping GSH."""
    rho = p.rho_ref
    u0 = uniaxial_prestrain(axis_at(theta_deg), opts, p)
    speeds, pol = ac.wave_speeds(ac.energy_point(p).stiffness(u0, rho), np.array([1.0, 0.0, 0.0]), rho)
    mesh, _, facets = geometry.interval(comm, opts.length, opts.cells)
    model = build_model(mesh, facets, opts, p)
    q = np.pi / opts.length
    set_prestrained_perturbation(model, u0, q, opts.amplitude, speeds[0])
    v = ufl.split(model.w)[model.block("v")]
    x = ufl.SpatialCoordinate(mesh)
    probes = [integral(v[i] * ufl.sin(q * x[0]), mesh) for i in range(3)]   # modal amplitude of v
    samples = [[a() for a in probes]]
    writer = None
    if out_dir is not None:
        st = model.state(model.w)
        writer = FieldWriter(mesh, out_dir, {"v": (v, "P1"), "strain": (st.u, "DG0"),
                                             "stress": (model.total_stress(st), "DG0")})
        writer.write(0.0)

    def record(t: float, step: int) -> None:
        samples.append([a() for a in probes])
        if writer is not None and step % opts.output_every == 0:
            writer.write(t)
    # dt and run length from the acoustic speeds only set the resolution; the fit does not use them
    dt = 2 * np.pi / (opts.steps_per_period * speeds[0] * q)
    n_steps = int(np.ceil(opts.periods * 2 * np.pi / (speeds[-1] * q * dt)))
    # The homogeneous prestress sigma0 enters every residual entry and cancels between cells only
    # to round-off, ~1e-16 sigma0 per entry: a relative tolerance on the small wave residual cannot be
    # met below that floor. An absolute tolerance of 1e-12 sigma_a lies above it and far below the
    # wave's residual (~ eps c rho q h / dt ~ 1e-2 at eps = 1e-8): one Newton step per time step.
    stepper = TimeStepper(model, scheme("cn"), solver_options={"snes_atol": 1e-12 * opts.axial_stress})
    t0 = time.perf_counter()
    stepper.run(n_steps * dt, dt, on_step=record)      # ends within round-off of n_steps dt
    wall = time.perf_counter() - t0
    if stepper.stats.steps != n_steps or stepper.stats.rejected:
        raise StepFailure(f"{stepper.stats.steps} steps ({stepper.stats.rejected} rejected) instead of "
                          f"{n_steps}: the frequency fit needs equal steps")
    measured, pol_measured = speeds_from_samples(np.array(samples), dt, q)
    return dict(theta_deg=theta_deg, c_acoustic=speeds.tolist(), c_transient=measured.tolist(),
                rel_difference=(np.abs(measured - speeds) / speeds).tolist(),
                polarisations_acoustic=pol.T.tolist(), polarisations_transient=pol_measured.T.tolist(),
                polarisation_error=polarisation_error(pol_measured, speeds, pol),
                steps=stepper.stats.steps, dt=dt, wall_time_s=wall)


# ----- the isotropic prestress -----

def isotropic_speeds(pressures: np.ndarray, p: Parameters) -> dict:
    """c_P and c_S for isotropic prestresses P (acoustic tensor), their log-log slopes, closed-form c_S."""
    rho = p.rho_ref
    rows = []
    for P in pressures:
        u0 = ac.prestrain_for_stress(P * np.eye(3), rho, p)
        c, _ = ac.wave_speeds(ac.energy_point(p).stiffness(u0, rho), np.array([1.0, 0.0, 0.0]), rho)
        rows.append((c[0], c[1], th.quasi_static_shear_speed(-np.trace(u0), rho, p)))
    cP, cS, cS_closed = map(np.array, zip(*rows))
    logP = np.log(pressures)
    return dict(pressures=pressures.tolist(), c_P=cP.tolist(), c_S=cS.tolist(),
                slope_P=float(np.polyfit(logP, np.log(cP), 1)[0]),
                slope_S=float(np.polyfit(logP, np.log(cS), 1)[0]),
                c_S_closed_form_max_rel_error=float(np.max(np.abs(cS - cS_closed) / cS_closed)))


# ----- pictures -----

def plot(curve: dict, transient: list[dict], iso: dict, opts: Options, path: Path) -> None:
    """Speeds against angle from the axis, quasi-P and quasi-S (lines acoustic tensor, circles transient); c(P)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax_p, ax_s, bx) = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    angles, speeds = np.array(curve["angles_deg"]), np.array(curve["speeds"])
    for k, name in enumerate(POLARISATIONS):
        ax = ax_p if k == 0 else ax_s
        ax.plot(angles, speeds[:, k], color=f"C{k}", lw=1.2, ls="--" if k == 2 else "-", label=name)
        ax.plot([r["theta_deg"] for r in transient], [r["c_transient"][k] for r in transient], "o",
                color=f"C{k}", mfc="none", ms=7)
    for ax, what in ((ax_p, "quasi-P"), (ax_s, "quasi-S")):
        ax.set(xlabel="angle between wave normal and compression axis [deg]", ylabel="speed [m/s]",
               title=f"{what}: lines acoustic tensor, circles GSH run", xticks=range(0, 91, 15))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"uniaxial prestress: {opts.axial_stress:.3g} Pa along the axis, "
                 f"{opts.lateral_ratio * opts.axial_stress:.3g} Pa across (K0 = {opts.lateral_ratio:g})")
    P = np.array(iso["pressures"])
    bx.loglog(P, iso["c_P"], "C0o-", ms=3, label=f"c_P (slope {iso['slope_P']:.6f})")
    bx.loglog(P, iso["c_S"], "C1s-", ms=3, label=f"c_S (slope {iso['slope_S']:.6f})")
    bx.loglog(P, iso["c_S"][0] * (P / P[0]) ** (1 / 6), "k:", label="P^(1/6)")
    bx.set(xlabel="isotropic prestress P [Pa]", ylabel="speed [m/s]", title="isotropic prestress: c ~ P^(1/6)")
    bx.grid(True, which="both", alpha=0.3)
    bx.legend(fontsize=8)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def run(opts: Options, p: Parameters, out_dir: Path, log=print) -> dict:
    """The scene: acoustic-tensor speeds against angle, transient runs at some angles, c against P."""
    rho = p.rho_ref
    log("waves: quasi-P and quasi-S speeds under uniaxial prestress, acoustic tensor against GSH transient")
    u_axis = uniaxial_prestrain(np.array([0.0, 0.0, 1.0]), opts, p)
    fine = np.linspace(0.0, 90.0, 91)
    curve = dict(angles_deg=fine.tolist(), speeds=ac.speeds_against_angle(u_axis, fine, rho, p).tolist())
    transient = []
    for theta in opts.angle_list():
        sub = out_dir / f"theta_{theta:g}"
        if MPI.COMM_WORLD.rank == 0:
            sub.mkdir(parents=True, exist_ok=True)
        MPI.COMM_WORLD.barrier()
        r = transient_speeds(theta, opts, p, out_dir=sub)
        # the same direction in the axis-z frame: rotational invariance of w, an extra check
        r["c_acoustic_axis_z"] = ac.speeds_against_angle(u_axis, np.array([theta]), rho, p)[0].tolist()
        transient.append(r)
        log(f"  theta = {theta:5.1f} deg: c acoustic " + " ".join(f"{c:9.4f}" for c in r["c_acoustic"])
            + " | transient " + " ".join(f"{c:9.4f}" for c in r["c_transient"])
            + f" m/s | max rel diff {max(r['rel_difference']):.2e}, polarisation "
            f"{max(r['polarisation_error']):.1e} ({r['steps']} steps, {r['wall_time_s']:.1f} s)")
    max_diff = max(max(r["rel_difference"]) for r in transient)
    max_pol = max(max(r["polarisation_error"]) for r in transient)
    iso = isotropic_speeds(np.geomspace(opts.pressure_min, opts.pressure_max, 13), p)
    log(f"isotropic: slope d ln c / d ln P = {iso['slope_P']:.8f} (P), {iso['slope_S']:.8f} (S); 1/6 = "
        f"{1 / 6:.8f}")
    log(f"max relative difference transient vs acoustic tensor: {max_diff:.2e}")
    plot(curve, transient, iso, opts, out_dir / "waves.png")
    return dict(prestrain_axis_z=u_axis.tolist(), Delta0=float(-np.trace(u_axis)),
                u_s=float(np.linalg.norm(u_axis - np.trace(u_axis) / 3 * np.eye(3))),
                acoustic=curve, transient=transient, max_rel_difference=max_diff, max_polarisation_error=max_pol,
                anisotropy_P=curve["speeds"][0][0] / curve["speeds"][-1][0], isotropic=iso,
                fields=sorted(str(pth.relative_to(out_dir)) for pth in out_dir.glob("theta_*/*.xdmf")))
