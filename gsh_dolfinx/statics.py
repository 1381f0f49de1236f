"""Static stress in the quasi-elastic regime: GSH at T_g = 0, no time stepping.

At T_g = 0 every transport term vanishes and the elastic strain follows the total
strain, d_t u = v_ij (2c-7xx, 2c-8 with alpha = lambda = 0). Starting from an unstrained
packing, u = sym(grad U) of a displacement U, and the stationary momentum balance
(2a-1 with v = 0) is div(pi) = rho g. Weak form (GSH_MODEL.md, stress positive in
compression, t = -pi n the traction the outside exerts on the body):

    F(U; w) = int pi(u(U), rho) : u(w) dx + int rho g . w dx + int_Gamma t . w ds = 0

for all test displacements w that vanish where U is prescribed, with pi =
material.elastic_stress (the energy 2b-2 differentiated by UFL). U is P2 vector Lagrange.
Plane strain on a 2D mesh (x horizontal, y vertical); axisymmetric (r = x, z = y) with
the hoop strain U_r/r and the measure 2 pi r dx, so that forces are in newtons.
The density is held at rho (strains of 1e-4 change it by as much): no density field.

The unloaded state is singular: the stiffness ~ sqrt(Delta) vanishes at Delta = 0, so a
Newton iteration from U = 0 has a zero Jacobian (1e-6 of the physical one with the
contact regularisation Delta_reg = 1e-12). What is done here:
 1. a linear predictor: the same weak form with the tangent stress -H(u_ref):u(U), H the
    energy Hessian (material.energy_hessian) at an isotropic compression u_ref = -Delta_ref I/3
    whose pressure is the scene's stress scale (e.g. rho g H / 2);
 2. Newton (petsc4py SNES, backtracking line search, MUMPS LU) on the full nonlinear form
    from the predictor. Near free surfaces Delta -> 0 and the stiffness with it; quadrature
    points lie inside cells, where Delta > 0, and points that lose contact (Delta < 0) carry
    no stress through the contact regularisation.
Load stepping in gravity does not help and is not done: for C = D = 0 the energy is
homogeneous (w ~ Delta^2.5), so the solution at gravity s g (tractions scaled alike) is
s^(2/3) times the one at g and each load step is the same problem; only the start
matters. Where Newton fails, the cause found so far is physical: no elastic state
inside the Coulomb cone exists (pile slopes above ~26 deg, a free surface meeting a
fully mobilised frictional wall); see docs/scenes/statics.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import ufl
from dolfinx import fem, geometry as dgeom
from dolfinx.mesh import Mesh
from dolfinx.mesh import MeshTagsMetaClass as MeshTags
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from . import material as mat
from . import theory as th
from .compat import expression, form, petsc_vec
from .output import FieldWriter
from .params import Parameters
from .validation import ParameterError

Expr = ufl.core.expr.Expr
PREFIX = "gsh_statics_"
STANDARD_GRAVITY = 9.81


@dataclass(frozen=True)
class StaticFields:
    """What a static scene solves: the displacement U (the elastic strain is sym grad U)."""

    def names(self) -> list[str]:
        """Names of the solved fields, for the scene table."""
        return ["U (displacement)"]


@dataclass
class StaticProblem:
    """Mesh, material and boundary data of one static stress problem."""

    mesh: Mesh
    facet_tags: MeshTags
    params: Parameters
    rho: float
    gravity: float = STANDARD_GRAVITY                  # |g| [m/s^2], pointing to -y
    axisymmetric: bool = False                         # r = x[0], z = x[1]
    fixed: dict[int, tuple[int, ...]] = field(default_factory=dict)   # marker -> fixed components
    tractions: dict[int, Callable] = field(default_factory=dict)     # marker -> (x, n) -> UFL 2-vector
    wall_friction: dict[int, Callable] = field(default_factory=dict)  # marker -> x -> mu_w(x), mobilised
    settlement: dict[int, Callable] = field(default_factory=dict)     # marker -> numpy x -> U_y (fixed there)
    stress_scale: float = 0.0                          # pressure of the predictor's u_ref [Pa]
    degree: int = 2

    def __post_init__(self) -> None:
        if self.mesh.topology.dim != 2:
            raise ParameterError(f"mesh dimension = {self.mesh.topology.dim} is not allowed "
                                 f"(allowed: 2, plane strain or axisymmetric)")
        if not self.params.rho_lp < self.rho < self.params.rho_cp:
            raise ParameterError(f"'rho' = {self.rho:g} is out of range (allowed: rho_lp = "
                                 f"{self.params.rho_lp:g} < rho < rho_cp = {self.params.rho_cp:g})")
        if not self.gravity >= 0:
            raise ParameterError(f"'gravity' = {self.gravity:g} is out of range (allowed: gravity >= 0)")
        if not self.stress_scale > 0:
            raise ParameterError(f"'stress_scale' = {self.stress_scale:g} is out of range "
                                 f"(allowed: stress_scale > 0)")


@dataclass
class StaticReport:
    """How the solve went."""

    converged: bool
    newton_its: int
    residual: float
    load_norm: float


def strain(U: Expr, axisymmetric: bool) -> Expr:
    """u = sym grad U as a 3 x 3 tensor: plane strain, or (r, z, theta) with hoop strain U_r/r."""
    g = ufl.grad(U)
    e = ufl.sym(g)
    hoop = U[0] / ufl.SpatialCoordinate(U.ufl_domain())[0] if axisymmetric else 0
    return ufl.as_matrix([[e[0, 0], e[0, 1], 0], [e[1, 0], e[1, 1], 0], [0, 0, hoop]])


def volume_weight(mesh: Mesh, axisymmetric: bool) -> Expr | float:
    """2 pi r for axisymmetric integrals (forces in N), 1 in plane strain (N per metre depth)."""
    return 2 * np.pi * ufl.SpatialCoordinate(mesh)[0] if axisymmetric else 1.0


def tangent_stress(eps: Expr, u_ref: fem.Constant, rho: float, p: Parameters) -> Expr:
    """Linearised stress -H(u_ref) : eps about the strain u_ref (a Constant: the predictor)."""
    H = mat.energy_hessian(u_ref, rho, p)
    i, j, k, l = ufl.indices(4)
    return ufl.as_tensor(-H[i, j, k, l] * eps[k, l], (i, j))


def normal_3d(mesh: Mesh) -> Expr:
    """Outward unit normal as a 3-vector."""
    n = ufl.FacetNormal(mesh)
    return ufl.as_vector([n[0], n[1], 0])


class StaticSolver:
    """Equilibrium div(pi(sym grad U)) = rho g for a displacement U, with SNES Newton."""

    def __init__(self, problem: StaticProblem) -> None:
        self.pb = pb = problem
        mesh = pb.mesh
        self.V = fem.VectorFunctionSpace(mesh, ("Lagrange", pb.degree))
        self.U = fem.Function(self.V, name="U")
        self.w = ufl.TestFunction(self.V)
        self.weight = volume_weight(mesh, pb.axisymmetric)
        # a fixed degree: UFL's estimate for the energy-derived stress runs to 40 and beyond
        q = {"quadrature_degree": 2 * pb.degree + (1 if pb.axisymmetric else 0)}
        self.dx = ufl.dx(domain=mesh, metadata=q)
        self.ds = ufl.Measure("ds", domain=mesh, subdomain_data=pb.facet_tags, metadata=q)
        self.g_vec = ufl.as_vector([0.0, -pb.gravity])
        self.bcs = self._dirichlet()
        Delta_ref = th.isotropic_compression(pb.stress_scale, pb.rho, pb.params)
        self.Delta_ref = Delta_ref
        # a Constant, not a literal: UFL would simplify the zero deviator of a literal into 0/0
        self.u_ref = u_ref = fem.Constant(mesh, -Delta_ref / 3 * np.eye(3))
        self._predictor = self._residual(lambda e: tangent_stress(e, u_ref, pb.rho, pb.params))
        self._nonlinear = self._residual(self.elastic_stress_of)

    # ----- the weak form -----
    def elastic_stress_of(self, eps: Expr) -> Expr:
        """pi(u) from the energy (material.elastic_stress)."""
        return mat.elastic_stress(eps, self.pb.rho, self.pb.params)

    def strain(self, U: Expr | None = None) -> Expr:
        """u = sym grad U (3 x 3) of the current displacement (or of U)."""
        return strain(self.U if U is None else U, self.pb.axisymmetric)

    def elastic_strain(self) -> Expr:
        """The elastic strain u: sym grad U (the packing was unstrained at U = 0)."""
        return self.strain()

    def stress(self) -> Expr:
        """pi of the current displacement (3 x 3, positive in compression)."""
        return self.elastic_stress_of(self.elastic_strain())

    def _residual(self, stress_of: Callable) -> ufl.Form:
        pb, w, W = self.pb, self.w, self.weight
        sig = stress_of(self.elastic_strain())
        F = ufl.inner(sig, self.strain(w)) * W * self.dx
        F += pb.rho * ufl.dot(self.g_vec, w) * W * self.dx
        x, n2 = ufl.SpatialCoordinate(pb.mesh), ufl.FacetNormal(pb.mesh)
        for marker, traction in pb.tractions.items():
            F += ufl.dot(traction(x, n2), w) * W * self.ds(marker)
        n = normal_3d(pb.mesh)
        for marker, mu in pb.wall_friction.items():
            # Janssen's wall: mobilised friction, upward force mu(x) (n.pi.n) per area
            F += mu(x) * ufl.dot(n, ufl.dot(sig, n)) * w[1] * W * self.ds(marker)
        return F

    def _dirichlet(self) -> list:
        pb = self.pb
        fdim = pb.mesh.topology.dim - 1
        bcs = []
        for marker, comps in pb.fixed.items():
            facets = pb.facet_tags.find(marker)
            for c in comps:
                Vc = self.V.sub(c)
                if c == 1 and marker in pb.settlement:       # prescribed vertical motion (a sagging base)
                    Vc_collapsed, _ = Vc.collapse()
                    value = fem.Function(Vc_collapsed)
                    value.interpolate(pb.settlement[marker])
                    dofs = fem.locate_dofs_topological((Vc, Vc_collapsed), fdim, facets)
                    bcs.append(fem.dirichletbc(value, dofs, Vc))
                    continue
                dofs = fem.locate_dofs_topological(Vc, fdim, facets)
                bcs.append(fem.dirichletbc(PETSc.ScalarType(0.0), dofs, Vc))
        return bcs

    # ----- solving -----
    def _snes(self, F: ufl.Form, options: dict):
        J = ufl.derivative(F, self.U, ufl.TrialFunction(self.V))
        L, a = form(F), form(J)
        b, A = fem_petsc.create_vector(L), fem_petsc.create_matrix(a)
        bcs = self.bcs

        def update(x):
            x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            x.copy(petsc_vec(self.U))
            petsc_vec(self.U).ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

        def residual(snes, x, bvec):
            update(x)
            with bvec.localForm() as bl:
                bl.set(0.0)
            fem_petsc.assemble_vector(bvec, L)
            fem_petsc.apply_lifting(bvec, [a], bcs=[bcs], x0=[x], scale=-1.0)
            bvec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            fem_petsc.set_bc(bvec, bcs, x, -1.0)

        def jacobian(snes, x, Amat, P):
            update(x)
            Amat.zeroEntries()
            fem_petsc.assemble_matrix(Amat, a, bcs=bcs)
            Amat.assemble()

        opts = PETSc.Options()
        for key, value in options.items():           # set every time: this prefix is ours alone
            opts[PREFIX + key] = value
        snes = PETSc.SNES().create(self.pb.mesh.comm)
        snes.setOptionsPrefix(PREFIX)
        snes.setFunction(residual, b)
        snes.setJacobian(jacobian, A)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        return snes, b

    def _run(self, F: ufl.Form, atol: float, max_it: int) -> tuple[bool, int, float]:
        snes, b = self._snes(F, {
            "snes_type": "newtonls", "snes_linesearch_type": "bt", "snes_rtol": 0.0,
            "snes_atol": atol, "snes_stol": 0.0, "snes_max_it": max_it, "ksp_type": "preonly",
            "pc_type": "lu", "pc_factor_mat_solver_type": "mumps", "snes_divergence_tolerance": -1})
        x = petsc_vec(self.U).copy()
        snes.solve(None, x)
        ok = snes.getConvergedReason() > 0
        if ok:
            x.copy(petsc_vec(self.U))
            self.U.x.scatter_forward()
        its, res = snes.getIterationNumber(), snes.getFunctionNorm()
        snes.destroy()
        return ok, its, res

    def load_norm(self) -> float:
        """Norm of the load vector (the residual at U = 0, full load)."""
        saved = self.U.x.array.copy()
        self.U.x.array[:] = 0.0
        snes, b = self._snes(self._nonlinear, {})
        x = petsc_vec(self.U).copy()
        snes.computeFunction(x, b)
        value = b.norm()
        snes.destroy()
        self.U.x.array[:] = saved
        return value

    def solve(self, rtol: float = 1e-10, max_it: int = 25) -> StaticReport:
        """Linear predictor, then Newton on the nonlinear form, to |F| < rtol |load|."""
        f0 = self.load_norm()
        self.U.x.array[:] = 0.0
        self._run(self._predictor, rtol * f0, 3)
        ok, its, res = self._run(self._nonlinear, rtol * f0, max_it)
        return StaticReport(ok, its, res, f0)

    # ----- post-processing -----
    def integrate(self, expr: Expr, marker: int | None = None) -> float:
        """int expr (2 pi r) dx, or over the facets with marker, summed over ranks."""
        measure = self.dx if marker is None else self.ds(marker)
        value = fem.assemble_scalar(form(expr * self.weight * measure))
        return self.pb.mesh.comm.allreduce(value, op=MPI.SUM)

    def weight_force(self) -> float:
        """Total weight rho g |Omega| (N, or N/m in plane strain)."""
        return self.integrate(fem.Constant(self.pb.mesh, self.pb.rho * self.pb.gravity))

    def reaction(self, marker: int, component: int = 1) -> float:
        """Force the fixed boundary `marker` exerts on the body along `component` (consistent reaction).

        It is the nonlinear residual tested with the function that is 1 in that component on
        the marker's dofs and 0 elsewhere: where the weak form holds, this equals the
        boundary integral of the traction, computed without differentiating the stress.
        """
        pb = self.pb
        fdim = pb.mesh.topology.dim - 1
        z = fem.Function(self.V)
        dofs = fem.locate_dofs_topological(self.V.sub(component), fdim, pb.facet_tags.find(marker))
        z.x.array[dofs] = 1.0
        F = ufl.replace(self._nonlinear, {self.w: z})
        value = fem.assemble_scalar(form(F))
        return -pb.mesh.comm.allreduce(value, op=MPI.SUM)

    def project(self, expr: Expr, degree: int = 1) -> fem.Function:
        """L2 projection of a scalar expression onto continuous P_degree (plain dx)."""
        V = fem.FunctionSpace(self.pb.mesh, ("Lagrange", degree))
        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        problem = fem_petsc.LinearProblem(
            u * v * self.dx, expr * v * self.dx, jit_params={"timeout": 600},
            petsc_options={"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})
        return problem.solve()


def evaluate(f: fem.Function, points: np.ndarray) -> np.ndarray:
    """Values of a scalar Function at points (N x 2 or N x 3), collective; NaN where outside."""
    mesh = f.function_space.mesh
    pts = np.zeros((len(points), 3))
    pts[:, : np.shape(points)[1]] = points
    tree = dgeom.BoundingBoxTree(mesh, mesh.topology.dim)
    candidates = dgeom.compute_collisions(tree, pts)
    cells = dgeom.compute_colliding_cells(mesh, candidates, pts)
    local = np.full(len(pts), np.nan)
    for i in range(len(pts)):
        links = cells.links(i)
        if len(links):
            local[i] = f.eval(pts[i], links[:1])[0]
    gathered = mesh.comm.allgather(local)
    out = np.full(len(pts), np.nan)
    for arr in gathered:                               # lowest rank that holds the point wins
        take = np.isnan(out) & ~np.isnan(arr)
        out[take] = arr[take]
    return out


def relative(a: float, b: float) -> float:
    """|a - b| / |b|."""
    return abs(a - b) / abs(b)


def cell_maximum(expr: Expr, mesh: Mesh) -> float:
    """Maximum over cells of a scalar expression interpolated into DG0, over all ranks."""
    V = fem.FunctionSpace(mesh, ("DG", 0))
    f = fem.Function(V)
    f.interpolate(expression(expr, V))
    n = V.dofmap.index_map.size_local
    local = f.x.array[:n].max() if n else -np.inf
    return mesh.comm.allreduce(local, op=MPI.MAX)


def write_fields(solver: StaticSolver, out_dir: Path) -> list[str]:
    """XDMF/HDF5 of U (P1), pi (DG0, positive in compression), P_Delta and the Coulomb yield ratio."""
    pb = solver.pb
    pi = solver.stress()
    writer = FieldWriter(pb.mesh, out_dir, {
        "U": (solver.U, "P1"),
        "pi": (pi, "DG0"),
        "P_Delta": (ufl.tr(pi) / 3, "DG0"),
        "yield_ratio": (mat.coulomb_yield_ratio(solver.elastic_strain(), pb.rho, pb.params), "DG0")})
    writer.write(0.0)
    return [path.name for path in writer.paths()]


def yield_ratio_max(solver: StaticSolver) -> float:
    """Largest (pi_s/P_Delta)/sqrt(2A/B) over cells: above 1 the state is outside the Coulomb cone."""
    return cell_maximum(mat.coulomb_yield_ratio(solver.elastic_strain(), solver.pb.rho, solver.pb.params),
                        solver.pb.mesh)


class StagedStaticSolver(StaticSolver):
    """A body built in stages: each cell is stress-free when placed, u = sym grad U - (sym grad U at placement).

    Cells not yet placed carry no weight and only a soft linear stiffness `soft` (1e-6 of the
    secant modulus at the predictor's compression), so that U stays defined there; they
    follow the placed material and exert forces of relative size ~1e-6 on it. The strain
    at placement is stored in DG2 (exact for plane strain with P2, where sym grad U is P1).
    Each stage starts from an incremental linear predictor with the tangent at an isotropic
    compression whose pressure grows with the stage (stress_scale k/stages): the exact
    tangent would be zero in the cells just placed and near the old free surface.
    """

    def __init__(self, problem: StaticProblem) -> None:
        if problem.tractions or problem.wall_friction or problem.settlement:
            raise ParameterError("staged construction supports gravity and fixed boundaries only "
                                 "(allowed: no tractions, wall_friction or settlement)")
        if problem.axisymmetric:
            raise ParameterError("axisymmetric = True is not allowed for staged construction (allowed: plane "
                                 "strain; the stored hoop strain U_r/r is undefined at r = 0)")
        mesh = problem.mesh
        self.active = fem.Function(fem.FunctionSpace(mesh, ("DG", 0)))
        self.placed = fem.Function(fem.TensorFunctionSpace(mesh, ("DG", 2), shape=(3, 3)))
        self.soft = fem.Constant(mesh, 0.0)
        super().__init__(problem)
        self.soft.value = 1e-6 * problem.stress_scale / self.Delta_ref
        self._placing = expression(self.strain(), self.placed.function_space)

    def elastic_strain(self) -> Expr:
        """u = sym grad U - sym grad U at placement."""
        return self.strain() - self.placed

    def _residual(self, stress_of: Callable) -> ufl.Form:
        pb, w, W, chi = self.pb, self.w, self.weight, self.active
        F = chi * ufl.inner(stress_of(self.elastic_strain()), self.strain(w)) * W * self.dx
        F += chi * pb.rho * ufl.dot(self.g_vec, w) * W * self.dx
        F += (1 - chi) * self.soft * ufl.inner(self.strain(), self.strain(w)) * W * self.dx
        return F

    def weight_force(self) -> float:
        """Weight of the placed material."""
        return self.integrate(self.active * self.pb.rho * self.pb.gravity)

    def place(self, cells: np.ndarray) -> None:
        """Mark local cells as placed now: stress-free at the current U."""
        dofmap = self.placed.function_space.dofmap
        bs = dofmap.index_map_bs
        current = fem.Function(self.placed.function_space)
        current.interpolate(self._placing)
        current.x.scatter_forward()
        for c in cells:
            d = dofmap.cell_dofs(c)
            idx = (bs * d[:, None] + np.arange(bs)[None, :]).ravel()
            self.placed.x.array[idx] = current.x.array[idx]
            self.active.x.array[self.active.function_space.dofmap.cell_dofs(c)] = 1.0

    def build(self, stage_cells: MeshTags, stages: int, rtol: float = 1e-10,
              max_it: int = 25) -> list[StaticReport]:
        """Place the cells tagged k at stage k = 1..stages (stress-free) and solve after each stage."""
        pb, w, W, chi = self.pb, self.w, self.weight, self.active
        U_prev = fem.Function(self.V)
        dU = self.U                                          # the unknown of the predictor
        F_increment = (ufl.replace(self._nonlinear, {self.U: U_prev})
                       + chi * ufl.inner(tangent_stress(self.strain(dU), self.u_ref, pb.rho, pb.params),
                                         self.strain(w)) * W * self.dx
                       + (1 - chi) * self.soft * ufl.inner(self.strain(dU), self.strain(w)) * W * self.dx)
        reports = []
        for k in range(1, stages + 1):
            self.place(stage_cells.find(k))
            Delta_k = th.isotropic_compression(pb.stress_scale * k / stages, pb.rho, pb.params)
            self.u_ref.value = -Delta_k / 3 * np.eye(3)
            f0 = self.load_norm()
            U_prev.x.array[:] = self.U.x.array
            self.U.x.array[:] = 0.0
            self._run(F_increment, rtol * f0, 3)
            self.U.x.array[:] += U_prev.x.array
            ok, its, res = self._run(self._nonlinear, rtol * f0, max_it)
            reports.append(StaticReport(ok, its, res, f0))
            if not ok:
                break
        return reports
