"""Silo with rough walls: the static GSH stress saturates with depth (Janssen effect).

Quasi-elastic regime (T_g = 0): div(pi) = rho g (2a-1) with the energy 2b-2, solved for
the displacement U by gsh_dolfinx.statics. Domain: the right half of a slot (plane strain)
or of a cylinder (axisymmetric), axis x = 0, wall x = D/2 (geometry.silo). Boundary data:
 - axis: U_x = 0; base: U = 0 (rigid, rough);
 - wall: U_x = 0 (rigid) and Janssen's fully mobilised Coulomb friction: the wall pushes
   the grains up with mu_w(d) (n.pi.n) per area. Near the free top the friction is faded
   in, mu_w(d) = mu_w (1 - exp(-d/l)), l = `fade` D: where the free surface meets a fully
   mobilised frictional wall no elastic state inside the Coulomb cone exists (Newton finds
   tension and yield there; in a real silo that corner is plastic);
 - top: a uniform overload q0 (as in Janssen experiments with a top mass): at a bare free
   surface Delta -> 0 and the wall drags the surface layer into tension.
Measured: the cross-section average sigma_zz(d), the wall stresses, K = sigma_xx(wall)/
<sigma_zz>, the effective friction -sigma_xz/sigma_xx at the wall, a Janssen fit
<sigma_zz>(d) = s_sat - (s_sat - s_0) exp(-d/lambda_J), and the force balances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI
from scipy.optimize import curve_fit

import geometry
from ..params import Parameters
from ..statics import (STANDARD_GRAVITY, StaticFields, StaticProblem, StaticSolver, evaluate, relative,
                       write_fields, yield_ratio_max)
from ..validation import ParameterError, check_all, setting

SUMMARY = ("silo with frictional walls: the mean sigma_zz saturates with depth, Janssen length fitted; "
           "solves the displacement U (T_g = 0)")
FIELDS = StaticFields()
TERMS = frozenset({"gravity"})


@dataclass(frozen=True)
class Options:
    """Settings of the silo scene (all settable with --set name=value)."""

    shape: str = setting("slot", "slot (plane strain) or cylinder (axisymmetric)", choices=("slot", "cylinder"))
    diameter: float = setting(1.0, "silo width / diameter D [m]", 0.0, 100.0, lo_open=True)
    height: float = setting(14.0, "fill height in units of D", 2.0, 100.0)
    size: float = setting(1.0 / 16, "mesh size in units of D", 0.005, 0.5)
    mu_w: float = setting(0.5, "wall friction coefficient mu_w", 0.0, 1.5, lo_open=True)
    overload: float = setting(0.5, "top overload q0 in units of rho g D", 0.0, 100.0)
    fade: float = setting(0.25, "depth over which wall friction fades in, in units of D", 0.0, 5.0, lo_open=True)
    fit_top: float = setting(1.0, "depth where the Janssen fit starts, in units of D", 0.0, 50.0)
    fit_bottom: float = setting(1.5, "distance above the base where the fit ends, in units of D", 0.0, 50.0)
    depths: int = setting(121, "depths at which the cross-section is sampled", 10, 100000)

    def __post_init__(self) -> None:
        check_all(self)
        if not self.fit_top + self.fit_bottom < self.height - 1.0:
            raise ParameterError(f"'fit_top' + 'fit_bottom' = {self.fit_top + self.fit_bottom:g} is out of "
                                 f"range (allowed: < height - 1 = {self.height - 1:g})")


def build_solver(opts: Options, p: Parameters) -> StaticSolver:
    """The static silo problem (half cross-section)."""
    D, H = opts.diameter, opts.height * opts.diameter
    mesh, _, facets = geometry.silo(MPI.COMM_WORLD, D / 2, H, opts.size * D)
    S = geometry.SILO
    q0 = opts.overload * p.rho_ref * STANDARD_GRAVITY * D
    fade = opts.fade * D

    def wall_mu(x):
        return opts.mu_w * (1 - ufl.exp(-(H - x[1]) / fade))
    problem = StaticProblem(
        mesh, facets, p, p.rho_ref, axisymmetric=(opts.shape == "cylinder"),
        fixed={S["bottom"]: (0, 1), S["axis"]: (0,), S["wall"]: (0,)},
        tractions={S["top"]: lambda x, n: -q0 * n}, wall_friction={S["wall"]: wall_mu},
        stress_scale=p.rho_ref * STANDARD_GRAVITY * D + q0)
    return StaticSolver(problem)


def janssen(d: np.ndarray, s_sat: float, s_0: float, lam: float) -> np.ndarray:
    """<sigma_zz>(d) of Janssen's slice balance with constant K and an overload s_0."""
    return s_sat - (s_sat - s_0) * np.exp(-d / lam)


def cross_section(values: np.ndarray, x: np.ndarray, cylinder: bool) -> np.ndarray:
    """Integral over the half cross-section of values sampled at x (last axis), per depth row."""
    w = 2 * np.pi * x if cylinder else np.ones_like(x)
    return np.trapz(values * w, x, axis=-1)


def run(opts: Options, p: Parameters, out_dir, log=print) -> dict:
    """The scene: solve, sample the stresses, fit Janssen, check force balances, plot."""
    comm = MPI.COMM_WORLD
    cyl = opts.shape == "cylinder"
    D, H = opts.diameter, opts.height * opts.diameter
    rho_g = p.rho_ref * STANDARD_GRAVITY
    log(f"silo: {opts.shape}, D = {D:g} m, fill {opts.height:g} D, mu_w = {opts.mu_w:g}, "
        f"overload {opts.overload:g} rho g D")
    solver = build_solver(opts, p)
    report = solver.solve()
    if not report.converged:
        raise RuntimeError(f"silo: Newton did not converge (|F| = {report.residual:.3e}); "
                           f"try a larger overload or fade")
    S = geometry.SILO
    pi = solver.stress()
    x_ = ufl.SpatialCoordinate(solver.pb.mesh)
    mu_of = solver.pb.wall_friction[S["wall"]]
    weight = solver.weight_force()
    q0 = opts.overload * rho_g * D
    overload_force = q0 * (np.pi * D**2 / 4 if cyl else D / 2)
    base_force = solver.reaction(S["bottom"])
    wall_force = solver.integrate(mu_of(x_) * pi[0, 0], S["wall"])
    balance = relative(base_force + wall_force, weight + overload_force)
    # sampled stresses
    depth = np.linspace(0.0, H, opts.depths)
    xs = np.linspace(0.0, D / 2, 33)
    Y, X = np.meshgrid(H - depth, xs, indexing="ij")
    s_zz = evaluate(solver.project(pi[1, 1]), np.c_[X.ravel(), Y.ravel()]).reshape(X.shape)
    wall_pts = np.c_[np.full_like(depth, D / 2), H - depth]
    s_xx_w = evaluate(solver.project(pi[0, 0]), wall_pts)
    s_xz_w = evaluate(solver.project(pi[0, 1]), wall_pts)
    area = np.pi * D**2 / 4 if cyl else D / 2
    s_avg = cross_section(s_zz, xs, cyl) / area
    mu_w_d = opts.mu_w * (1 - np.exp(-depth / (opts.fade * D)))
    tau_w = mu_w_d * s_xx_w                                 # friction the wall exerts (BC)
    K = s_xx_w / s_avg
    mu_eff = -s_xz_w / s_xx_w                               # from the computed stress at the wall
    perimeter = np.pi * D if cyl else 1.0                   # per half cross-section
    friction_above = np.concatenate([[0.0], np.cumsum(0.5 * (tau_w[1:] + tau_w[:-1]) * np.diff(depth))])
    slice_error = np.abs(s_avg * area + perimeter * friction_above - (rho_g * depth * area + q0 * area)) \
        / (rho_g * H * area + q0 * area)
    # Janssen fit away from the top (friction faded in) and the base
    keep = (depth >= opts.fit_top * D) & (depth <= H - opts.fit_bottom * D)
    (s_sat, s_0, lam), _ = curve_fit(janssen, depth[keep], s_avg[keep],
                                     p0=(s_avg[keep][-1], s_avg[keep][0], D))
    fit_rms = float(np.sqrt(np.mean((janssen(depth[keep], s_sat, s_0, lam) - s_avg[keep]) ** 2)) / s_sat)
    deep = keep & (depth >= depth[keep][-1] - 2 * D)       # the deepest 2 D of the fit range
    K_sat = float(np.mean(K[deep]))
    mu_sat = float(np.mean(mu_eff[deep]))
    geometric = D / 4 if cyl else D / 2                     # area / perimeter of the cross-section
    lam_janssen = geometric / (opts.mu_w * K_sat)
    tau_sat = float(np.mean(tau_w[deep]))
    result = dict(
        shape=opts.shape, newton_its=report.newton_its, weight=weight, overload_force=overload_force,
        base_force=base_force, wall_force=wall_force, equilibrium_rel_error=balance,
        slice_balance_max_rel_error=float(np.max(slice_error)),
        janssen_length=lam, janssen_length_over_D=lam / D, sigma_sat=s_sat, sigma_0=s_0, fit_rms_rel=fit_rms,
        K=K_sat, mu_eff=mu_sat, janssen_length_from_K=lam_janssen,
        janssen_length_rel_diff=relative(lam, lam_janssen),
        sigma_sat_over_rho_g_lambda=s_sat / (rho_g * lam),
        wall_shear_sat_over_rho_g_geometric=tau_sat / (rho_g * geometric),
        sigma_sat_from_wall_shear_rel_diff=relative(s_sat, tau_sat / (opts.mu_w * K_sat)),
        yield_ratio_max=yield_ratio_max(solver), fields=write_fields(solver, out_dir),
        depth=depth, sigma_zz_avg=s_avg, K_profile=K, mu_eff_profile=mu_eff)
    log(f"  {report.newton_its} Newton its; (base + wall)/(weight + overload) - 1 = {balance:.1e}")
    log(f"  Janssen fit: lambda_J = {lam / D:.4f} D, sigma_sat = {s_sat:.1f} Pa (rms {fit_rms:.1e}); "
        f"K = {K_sat:.4f}, mu_eff = {mu_sat:.4f}, geometric/(mu_w K) = {lam_janssen / D:.4f} D")
    log(f"  sigma_sat/(rho g lambda_J) = {result['sigma_sat_over_rho_g_lambda']:.4f}, wall shear at "
        f"saturation / (rho g A/P) = {result['wall_shear_sat_over_rho_g_geometric']:.4f}, "
        f"slice balance max error {result['slice_balance_max_rel_error']:.1e}")
    if comm.rank == 0:
        plot(result, opts, rho_g, out_dir / "janssen.png")
    comm.barrier()
    return result


def plot(res: dict, opts: Options, rho_g: float, path) -> None:
    """<sigma_zz> against depth with the Janssen fit and the hydrostatic line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    D = opts.diameter
    d = np.asarray(res["depth"])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True)
    ax.plot(d / D, np.asarray(res["sigma_zz_avg"]) / (rho_g * D), "k-", label="GSH, cross-section mean")
    ax.plot(d / D, janssen(d, res["sigma_sat"], res["sigma_0"], res["janssen_length"]) / (rho_g * D), "C1--",
            label=f"Janssen fit, lambda_J = {res['janssen_length_over_D']:.2f} D")
    ax.plot(d / D, (d + opts.overload * D) / D, "C0:", label="hydrostatic rho g d + q0")
    ax.set(xlabel="depth / D", ylabel="<sigma_zz> / (rho g D)", ylim=(0, 1.3 * res["sigma_sat"] / (rho_g * D)),
           title=f"{opts.shape}, mu_w = {opts.mu_w:g}")
    ax.legend(loc="lower right")
    ax2.plot(d / D, res["K_profile"], label="K = sigma_xx(wall)/<sigma_zz>")
    ax2.plot(d / D, res["mu_eff_profile"], label="-sigma_xz/sigma_xx at the wall")
    ax2.set(xlabel="depth / D", ylim=(0, 1), title="stress ratios")
    ax2.legend()
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)
