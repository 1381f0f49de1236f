"""Point (line) load on a granular layer: the static GSH stress under and beside the load.

Quasi-elastic regime (T_g = 0): div(pi) = rho g (2a-1) with the energy 2b-2, solved for
the displacement U by gsh_dolfinx.statics. Plane strain: a layer of depth H on a rigid
rough base (U = 0), frictionless rigid side walls at x = +-W (U_x = 0), compressed by its
own weight and a uniform overload q0 on the top; a line load F (N per metre) is spread
uniformly over the strip |x| < a of the top (geometry.layer, right half, U_x = 0 on the axis).
The overload is needed: on a bare free surface (Delta -> 0) a strip load has no elastic
state inside the Coulomb cone beside it (the bearing-capacity failure of soil mechanics,
q_ult ~ q0 N_q); Newton then finds tension and yield at the edge of the strip.

Reference shape: Flamant's linear-elastic half-plane solution, sigma_zz = 2 F z^3 /
(pi (x^2 + z^2)^2), 2F/(pi z) on the axis. The GSH result is compared through the stress
the load adds, s(x, z) = sigma_zz - q0 - rho g z (weight and overload alone give the
uniaxial column, sigma_zz = q0 + rho g z, exactly). Where s is small against the prestress
(q0 >> rho g H) the medium is a homogeneously prestressed, anisotropic linear-elastic
half-plane for the load, and a line load on such a half-plane gives a radial stress field
s = F f(theta)/r: the axial decay exponent is 1 as for Flamant, and the angular shape f
differs from Flamant's by the stress-induced anisotropy of the tangent stiffness. Measured: the exponent of s(0, z) for a << z << H, the lateral half-width at
half maximum of s(x, z)/z against Flamant's sqrt(sqrt(2) - 1) = 0.6436, and the force balance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

import geometry
from ..params import Parameters
from ..statics import (STANDARD_GRAVITY, StaticFields, StaticProblem, StaticSolver, evaluate, relative,
                       write_fields, yield_ratio_max)
from ..validation import ParameterError, check_all, setting

SUMMARY = ("line load on a granular layer: vertical stress against depth and lateral distance vs Flamant; "
           "solves the displacement U (T_g = 0)")
FIELDS = StaticFields()
TERMS = frozenset({"gravity"})
FLAMANT_HALF_WIDTH = math.sqrt(math.sqrt(2.0) - 1.0)      # x/z where 2Fz^3/(pi(x^2+z^2)^2) halves


@dataclass(frozen=True)
class Options:
    """Settings of the point-load scene (all settable with --set name=value)."""

    depth: float = setting(1.0, "layer depth H [m]", 0.0, 100.0, lo_open=True)
    half_width: float = setting(2.0, "half-width W of the layer in units of H", 0.5, 20.0)
    load_width: float = setting(0.02, "half-width a of the loaded strip in units of H", 1e-4, 0.2)
    force: float = setting(0.2, "line load F in units of rho g H^2 (N/m)", 0.0, 1e4, lo_open=True)
    overload: float = setting(5.0, "uniform overload q0 on the top in units of rho g H", 0.0, 1e4)
    size: float = setting(0.08, "largest mesh size in units of H", 0.005, 0.5)
    size_min: float = setting(0.0025, "mesh size at the load in units of H", 1e-4, 0.5)
    fit_from: float = setting(5.0, "the axial fit starts at depth fit_from * a", 1.0, 1e4)
    fit_to: float = setting(0.25, "the axial fit ends at depth fit_to * H", 0.01, 0.9)

    def __post_init__(self) -> None:
        check_all(self)
        if not self.size_min <= self.size:
            raise ParameterError(f"'size_min' = {self.size_min:g} is out of range (allowed: size_min <= "
                                 f"size = {self.size:g})")
        if not self.fit_from * self.load_width < self.fit_to:
            raise ParameterError(f"'fit_from' = {self.fit_from:g}: fit_from * load_width must lie below "
                                 f"fit_to = {self.fit_to:g}")


def build_solver(opts: Options, p: Parameters) -> StaticSolver:
    """Layer under gravity with the strip load (right half)."""
    H = opts.depth
    a = opts.load_width * H
    F = opts.force * p.rho_ref * STANDARD_GRAVITY * H**2
    mesh, _, facets = geometry.layer(MPI.COMM_WORLD, opts.half_width * H, H, a, opts.size * H, opts.size_min * H)
    L = geometry.LAYER
    q, q0 = F / (2 * a), opts.overload * p.rho_ref * STANDARD_GRAVITY * H
    problem = StaticProblem(
        mesh, facets, p, p.rho_ref, fixed={L["bottom"]: (0, 1), L["axis"]: (0,), L["side"]: (0,)},
        tractions={L["load"]: lambda x, n: -(q0 + q) * n, L["top"]: lambda x, n: -q0 * n},
        stress_scale=p.rho_ref * STANDARD_GRAVITY * H / 2 + q0)
    return StaticSolver(problem)


def decay_exponent(z: np.ndarray, s: np.ndarray) -> float:
    """n of s ~ z^(-n), least squares in log-log."""
    return float(-np.polyfit(np.log(z), np.log(s), 1)[0])


def half_width_at_half_maximum(x: np.ndarray, s: np.ndarray) -> float:
    """x where s (decreasing from s[0] at x = 0) first drops to s[0]/2, by linear interpolation."""
    below = np.nonzero(s <= s[0] / 2)[0]
    if not below.size:
        return float("nan")
    i = below[0]
    return float(x[i - 1] + (s[0] / 2 - s[i - 1]) * (x[i] - x[i - 1]) / (s[i] - s[i - 1]))


def run(opts: Options, p: Parameters, out_dir, log=print) -> dict:
    """The scene: solve, sample sigma_zz on the axis and across, compare with Flamant, plot."""
    comm = MPI.COMM_WORLD
    H, a = opts.depth, opts.load_width * opts.depth
    rho_g = p.rho_ref * STANDARD_GRAVITY
    F = opts.force * rho_g * H**2
    q0 = opts.overload * rho_g * H
    log(f"point_load: layer H = {H:g} m, line load F = {opts.force:g} rho g H^2 on |x| < {a:g} m, overload {opts.overload:g} rho g H")
    solver = build_solver(opts, p)
    report = solver.solve()
    if not report.converged:
        raise RuntimeError(f"point_load: Newton did not converge (|F| = {report.residual:.3e})")
    L = geometry.LAYER
    weight = solver.weight_force()
    base_force = solver.reaction(L["bottom"])
    balance = relative(base_force, weight + F / 2 + q0 * opts.half_width * H)
    s_zz = solver.project(solver.stress()[1, 1])
    z = np.geomspace(a, H, 80)                               # depth below the surface
    s_axis = evaluate(s_zz, np.c_[np.zeros_like(z), H - z]) - q0 - rho_g * z
    fit = (z >= opts.fit_from * a) & (z <= opts.fit_to * H)
    exponent = decay_exponent(z[fit], s_axis[fit])
    prefactor = float(np.exp(np.mean(np.log(s_axis[fit] * z[fit] / F))))   # s = c F / z: c (Flamant 2/pi)
    lateral = {}
    xs = np.linspace(0.0, opts.half_width * H, 161)
    for zl in (0.1 * H, 0.2 * H, 0.4 * H):
        s_lat = evaluate(s_zz, np.c_[xs, np.full_like(xs, H - zl)]) - q0 - rho_g * zl
        lateral[f"{zl / H:g}"] = dict(x=xs, s=s_lat, hwhm_over_z=half_width_at_half_maximum(xs, s_lat) / zl)
    result = dict(
        newton_its=report.newton_its, weight=weight, load=F / 2, base_force=base_force,
        equilibrium_rel_error=balance, axial_decay_exponent=exponent, flamant_exponent=1.0,
        axial_prefactor=prefactor, flamant_prefactor=2 / np.pi,
        axial_prefactor_rel_diff=relative(prefactor, 2 / np.pi),
        hwhm_over_depth={k: v["hwhm_over_z"] for k, v in lateral.items()},
        flamant_hwhm_over_depth=FLAMANT_HALF_WIDTH, yield_ratio_max=yield_ratio_max(solver),
        fields=write_fields(solver, out_dir), axis_depth=z, axis_excess_stress=s_axis)
    log(f"  {report.newton_its} Newton its; base force/(weight + overload + load) - 1 = {balance:.1e}")
    log(f"  axis: s ~ z^-{exponent:.4f} (Flamant 1), s z/F = {prefactor:.4f} (Flamant 2/pi = {2 / np.pi:.4f})")
    log("  lateral half-width at half maximum / depth: "
        + ", ".join(f"z = {k} H: {v['hwhm_over_z']:.3f}" for k, v in lateral.items())
        + f" (Flamant {FLAMANT_HALF_WIDTH:.3f})")
    if comm.rank == 0:
        plot(result, lateral, opts, F, out_dir / "point_load.png")
    comm.barrier()
    return result


def plot(res: dict, lateral: dict, opts: Options, F: float, path) -> None:
    """Axial excess stress against depth (log-log) and lateral profiles, with Flamant's."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    H = opts.depth
    z = np.asarray(res["axis_depth"])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True)
    ax.loglog(z / H, np.asarray(res["axis_excess_stress"]) * H / F, "k-", label="GSH: sigma_zz - q0 - rho g z")
    ax.loglog(z / H, 2 / (np.pi * z / H), "C0:", label="Flamant 2F/(pi z)")
    ax.axvspan(opts.fit_from * opts.load_width, opts.fit_to, color="0.9", label="fit range")
    ax.set(xlabel="depth z / H", ylabel="excess stress on the axis x H/F",
           title=f"decay exponent {res['axial_decay_exponent']:.3f} (Flamant 1)")
    ax.legend()
    for k, (key, prof) in enumerate(lateral.items()):
        zl = float(key) * H
        x = np.asarray(prof["x"])
        ax2.plot(x / zl, np.asarray(prof["s"]) / prof["s"][0], color=f"C{k}", label=f"GSH, z = {key} H")
        ax2.plot(x / zl, 1 / (1 + (x / zl) ** 2) ** 2, color=f"C{k}", ls=":")
    ax2.set(xlim=(0, 3), xlabel="x / z", ylabel="excess stress / its value on the axis",
            title="lateral profiles (dotted: Flamant)")
    ax2.legend()
    for a in (ax, ax2):
        a.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=100)
    plt.close(fig)
