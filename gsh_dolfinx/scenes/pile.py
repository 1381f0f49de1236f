"""Sand pile: the static GSH stress in a 2D wedge and an axisymmetric cone on a rigid rough base.

Quasi-elastic regime (T_g = 0): the equilibrium div(pi) = rho g of eq. 2a-1 with the
nonlinear energy 2b-2, solved for the displacement U by gsh_dolfinx.statics (no time
stepping). The pile is the right half of its cross-section (gmsh, geometry.pile):
U_x = 0 on the symmetry axis, U = 0 on the base (rigid and rough: no slip), the slope
is free. Reported: the base-pressure profile sigma_zz(r, 0), whether it dips under the
apex (dip = 1 - p(0)/max p), global equilibrium (base force = weight), and the largest
Coulomb yield ratio (above 1 the elastic state has left the Coulomb cone of 2b-3).
Optionally a sweep over slope angles finds where the elastic solution stops existing,
and the wedge can be built in stages (history), each part stress-free when placed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

import geometry
from .. import theory as th
from ..params import Parameters
from ..statics import (STANDARD_GRAVITY, StagedStaticSolver, StaticFields, StaticProblem, StaticReport,
                       StaticSolver, evaluate, relative, write_fields, yield_ratio_max)
from ..validation import ParameterError, check_all, setting

SUMMARY = ("static sand pile (wedge and cone, rigid rough base): base-pressure profile and dip; "
           "solves the displacement U (T_g = 0)")
FIELDS = StaticFields()
TERMS = frozenset({"gravity"})
SHAPES = ("wedge", "cone")


@dataclass(frozen=True)
class Options:
    """Settings of the pile scene (all settable with --set name=value)."""

    radius: float = setting(1.0, "base half-width of the wedge / base radius of the cone [m]", 0.0, 100.0,
                            lo_open=True)
    angle_deg: float = setting(15.0, "slope angle [deg] (elastic states exist up to ~26 wedge, ~18 cone)",
                               1.0, 45.0)
    size: float = setting(0.025, "mesh size as a fraction of the radius", 0.002, 0.5)
    shapes: str = setting("wedge,cone", "comma-separated shapes to run: wedge (plane strain), cone (axisymmetric)")
    samples: int = setting(101, "points of the base-pressure profile", 5, 10000)
    sweep: str = setting("", "comma-separated slope angles [deg] for an existence sweep (empty: none)")
    history: str = setting("at_once", "how the pile is built: at_once (gravity on a stress-free pile), "
                                      "point_source (nested piles), rain (horizontal layers); staged builds are wedge "
                                      "only and do not converge yet (docs/scenes/statics.md)",
                           choices=("at_once", "point_source", "rain"))
    stages: int = setting(10, "construction stages (point_source, rain)", 2, 1000)
    sag: float = setting(0.0, "base sags by U_y = -sag H Delta_H (1 - r^2/R^2), Delta_H the compression at "
                              "pressure rho g H (0: rigid base)", 0.0, 100.0)

    def __post_init__(self) -> None:
        check_all(self)
        shapes = self.shape_list()
        if not shapes or any(s not in SHAPES for s in shapes):
            raise ParameterError(f"'shapes' = {self.shapes!r} is not allowed (allowed: comma-separated "
                                 f"from {', '.join(SHAPES)})")
        if self.history != "at_once" and "cone" in shapes:
            raise ParameterError(f"'history' = {self.history!r} is not allowed with the cone (allowed: "
                                 f"shapes=wedge for staged construction)")
        try:
            angles = self.sweep_angles()
        except ValueError:
            raise ParameterError(f"'sweep' = {self.sweep!r} must be a comma-separated list of numbers") from None
        if any(not 1.0 <= a <= 45.0 for a in angles):
            raise ParameterError(f"'sweep' = {self.sweep!r}: allowed angles 1 <= angle <= 45")

    def shape_list(self) -> list[str]:
        """The shapes to run."""
        return [s.strip() for s in self.shapes.split(",") if s.strip()]

    def sweep_angles(self) -> list[float]:
        """The sweep angles as floats."""
        return [float(a) for a in self.sweep.split(",") if a.strip()]


def build_solver(shape: str, radius: float, angle_deg: float, size: float, p: Parameters,
                 sag: float = 0.0, history: str = "at_once", stages: int = 1) -> StaticSolver:
    """The static problem of one pile: axis on rollers, rough base (rigid or sagging), free slope."""
    mesh, cells, facets = geometry.pile(MPI.COMM_WORLD, radius, angle_deg, size * radius,
                                        stages if history != "at_once" else 1,
                                        "rain" if history == "rain" else "point_source")
    height = radius * math.tan(math.radians(angle_deg))
    P = geometry.PILE
    rho_g_h = p.rho_ref * STANDARD_GRAVITY * height
    depth = sag * height * th.isotropic_compression(rho_g_h, p.rho_ref, p)

    def sagging(x):
        return -depth * (1.0 - (x[0] / radius) ** 2)
    problem = StaticProblem(mesh, facets, p, p.rho_ref, axisymmetric=(shape == "cone"),
                            fixed={P["base"]: (0, 1), P["axis"]: (0,)},
                            settlement={P["base"]: sagging} if sag > 0 else {},
                            stress_scale=rho_g_h / 2)
    if history == "at_once":
        return StaticSolver(problem)
    solver = StagedStaticSolver(problem)
    solver.stage_cells = cells                  # cell tag k = the part placed at stage k
    return solver


def solve_for(solver: StaticSolver, opts: Options) -> StaticReport:
    """Solve at once, or build the pile stage by stage; the report of the last solve."""
    if opts.history == "at_once":
        return solver.solve()
    reports = solver.build(solver.stage_cells, opts.stages)
    last = reports[-1]
    converged = last.converged and len(reports) == opts.stages
    return StaticReport(converged, sum(r.newton_its for r in reports), last.residual, last.load_norm)


def base_pressure(solver: StaticSolver, radius: float, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """sigma_zz on the base, r from 0 to radius (P1 projection of pi_zz)."""
    r = np.linspace(0.0, radius, samples)
    p_zz = evaluate(solver.project(solver.stress()[1, 1]), np.c_[r, np.zeros_like(r)])
    return r, p_zz


def dip_of(p_zz: np.ndarray) -> float:
    """1 - p(apex)/max p: 0 without a dip, the relative depth of the dip otherwise."""
    return float(1.0 - p_zz[0] / np.max(p_zz))


def solve_pile(shape: str, opts: Options, p: Parameters, angle_deg: float, log, out_dir=None) -> dict:
    """Solve one pile; its profile, dip, equilibrium errors and yield ratio."""
    solver = build_solver(shape, opts.radius, angle_deg, opts.size, p, opts.sag, opts.history, opts.stages)
    report = solve_for(solver, opts)
    result = dict(shape=shape, angle_deg=angle_deg, converged=report.converged, newton_its=report.newton_its)
    if not report.converged:
        log(f"  {shape} {angle_deg:g} deg: no converged elastic state (|F| = {report.residual:.2e})")
        return result
    height = opts.radius * math.tan(math.radians(angle_deg))
    weight = solver.weight_force()
    base_force = solver.reaction(geometry.PILE["base"])
    traction_force = solver.integrate(solver.stress()[1, 1], geometry.PILE["base"])
    r, p_zz = base_pressure(solver, opts.radius, opts.samples)
    scale = p.rho_ref * STANDARD_GRAVITY * height
    result.update(
        height=height, weight=weight, base_force=base_force,
        equilibrium_rel_error=relative(base_force, weight),
        traction_integral_rel_error=relative(traction_force, weight),
        dip=dip_of(p_zz), p_apex_over_rho_g_h=p_zz[0] / scale, p_max_over_rho_g_h=np.max(p_zz) / scale,
        r_of_max=float(r[np.argmax(p_zz)]), yield_ratio_max=yield_ratio_max(solver),
        profile_r=r, profile_p_over_rho_g_h=p_zz / scale)
    if out_dir is not None:
        sub = out_dir / shape
        if MPI.COMM_WORLD.rank == 0:
            sub.mkdir(parents=True, exist_ok=True)
        MPI.COMM_WORLD.barrier()
        result["fields"] = [f"{shape}/{name}" for name in write_fields(solver, sub)]
    log(f"  {shape} {angle_deg:g} deg: {report.newton_its} Newton its, base force/weight - 1 = "
        f"{base_force / weight - 1:.1e}, dip = {result['dip']:.4f}, p(0)/(rho g H) = "
        f"{result['p_apex_over_rho_g_h']:.3f}, max at r = {result['r_of_max']:.3f} m, "
        f"yield ratio max {result['yield_ratio_max']:.3f}")
    return result


def plot_profiles(piles: list[dict], path) -> None:
    """Base pressure / (rho g H) against r/R for every shape solved."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    ax.plot([0, 1], [1, 0], "k:", label="local overburden rho g h(r)")
    for k, res in enumerate(piles):
        if not res["converged"]:
            continue
        r = np.asarray(res["profile_r"])
        ax.plot(r / r[-1], res["profile_p_over_rho_g_h"], color=f"C{k}",
                label=f"{res['shape']}, {res['angle_deg']:g} deg (dip {res['dip']:.3f})")
    ax.set(xlabel="r / R", ylabel="base pressure sigma_zz / (rho g H)", ylim=(0, None),
           title="GSH static pile on a rigid rough base")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(opts: Options, p: Parameters, out_dir, log=print) -> dict:
    """The scene: each shape at opts.angle_deg, plot and fields; then the optional angle sweep."""
    log(f"pile: static GSH stress, slope {opts.angle_deg:g} deg, rigid rough base, built {opts.history}")
    piles = [solve_pile(shape, opts, p, opts.angle_deg, log, out_dir) for shape in opts.shape_list()]
    plot_profiles(piles, out_dir / "base_pressure.png")
    sweep = [solve_pile(shape, opts, p, a, log) for shape in opts.shape_list() for a in opts.sweep_angles()]
    for res in sweep:
        for key in ("profile_r", "profile_p_over_rho_g_h"):
            res.pop(key, None)
    return dict(piles=piles, sweep=sweep, converged=all(r["converged"] for r in piles),
                dip={r["shape"]: r.get("dip") for r in piles})
