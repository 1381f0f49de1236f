"""A GSH model: the fields a scene solves, their mixed space, and the residual of one time step.

Only the declared fields are allocated and assembled; a field that is not solved is
held at its given value (a Constant). Terms are switched on by name; a term that
cannot act (everything proportional to T_g when T_g is held at 0) is left out of the
forms. The time derivative is a linear combination of the current and earlier states
with coefficients held in Constants, so that backward Euler, Crank-Nicolson and
variable-step BDF2 share one compiled form per scheme family.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.mesh import Mesh
from dolfinx.mesh import MeshTagsMetaClass as MeshTags

from . import kinematics as kin
from . import material as mat
from . import transport as tr
from .compat import function_space
from .params import Parameters

TERMS = frozenset({
    "softening",               # alpha(T_g): reduced gear ratio in 2c-7xx/2c-8 and (1-alpha) pi in 2c-2
    "dilatancy",               # alpha1(T_g): u*:v* in 2c-7xx and -alpha1 P_Delta u* in 2c-2a
    "shear_relaxation",        # -lambda T_g u* (2c-8)
    "compression_relaxation",  # -lambda1 T_g Delta (2c-7xx)
    "viscosity",               # -eta_g v* (2c-2a) and eta1 v_s^2 heating (2c-4)
    "bulk_viscosity",          # -zeta_g v_ll (2c-2) and zeta1 v_ll^2 heating (2c-4)
    "seismic_pressure",        # P_T (2b-5)
    "heat_diffusion",          # div(kappa1 T_g grad T_g) (2c-4)
    "compression_heating",     # T_g D(rho b)/Dt from b(rho), where density evolves
    "gravity",                 # rho g in the momentum balance
})
THERMAL_TERMS = TERMS - {"gravity"}   # all vanish identically at T_g = 0


class ModelError(ValueError):
    """A scene asked for a combination of fields and terms the model cannot build."""


@dataclass(frozen=True)
class Fields:
    """Which fields a scene solves; the others are held at their initial values."""

    velocity: tuple[str, ...] = ()     # solved Cartesian components of v, e.g. ("y",)
    shear: tuple[str, ...] = ()        # solved components of u* (keys of kinematics.SHEAR_BASIS)
    compression: bool = False          # solve Delta = -tr u (2c-7xx)
    temperature: bool = False          # solve T_g (2c-4)
    density: bool = False              # solve rho (2c-1)

    def names(self) -> list[str]:
        """Names of the solved fields, for tables and summaries."""
        out = [f"v_{c}" for c in self.velocity] + [f"u*_{c}" for c in self.shear]
        out += ["Delta"] * self.compression + ["T_g"] * self.temperature + ["rho"] * self.density
        return out


@dataclass
class VelocityBC:
    """Dirichlet condition on one velocity component on the facets with a marker."""

    component: str
    marker: int
    value: Callable[[float], float] = lambda t: 0.0


@dataclass
class StressControl:
    """Mixed control of a homogeneous sample: an unknown velocity-gradient mode held at a target stress.

    The velocity gradient is L = L_prescribed(t) + c D, with c a DG0 unknown, and c is fixed by
    the algebraic equation S : sigma = target(t) at the new time level (e.g. triaxial compression
    at constant lateral stress: D = diag(1, 1, 0), S = diag(1, 1, 0)/2).
    """

    gradient: np.ndarray                       # D (3x3): the velocity-gradient mode c multiplies
    stress: np.ndarray                         # S (3x3): the controlled stress component S : sigma
    target: Callable[[float], float]           # target(t) of S : sigma [Pa]
    scale: float = 1.0                         # stress scale of the equation [Pa], for conditioning


@dataclass
class ModelSpec:
    """Everything a model needs: mesh, fields, terms, material, initial and boundary data."""

    mesh: Mesh
    fields: Fields
    terms: frozenset[str]
    params: Parameters
    rho0: float
    Delta0: float
    T_a: float
    degree: int = 2
    quadrature_degree: int | None = None             # default 2 degree: exact for the mass terms
    facet_tags: MeshTags | None = None
    T0: float | None = None                          # initial T_g (default T_a)
    shear0: Callable[[np.ndarray], np.ndarray] | None = None   # x -> (n_shear, n_points)
    velocity_gradient: Callable[[float], np.ndarray] | None = None  # prescribed 3x3 L(t)
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_bcs: list[VelocityBC] = field(default_factory=list)
    tractions: dict[int, Callable[[float], np.ndarray]] = field(default_factory=dict)
    stress_control: list[StressControl] = field(default_factory=list)   # only with a prescribed L


@dataclass
class State:
    """The physical fields of one time level as UFL expressions (solved or held)."""

    v: ufl.core.expr.Expr
    L: ufl.core.expr.Expr
    shear: list
    Delta: ufl.core.expr.Expr
    T: ufl.core.expr.Expr
    rho: ufl.core.expr.Expr
    shear_names: tuple[str, ...] = ()

    @property
    def u(self) -> ufl.core.expr.Expr:
        """Elastic strain u = -Delta I/3 + u*."""
        return -self.Delta / 3 * ufl.Identity(3) + self.ustar

    @property
    def ustar(self) -> ufl.core.expr.Expr:
        """Deviatoric elastic strain from its solved components."""
        return kin.deviatoric_tensor(self.shear, self.shear_names)


class GSHModel:
    """Mixed space, unknowns at three time levels, and the residual and Jacobian of one step."""

    def __init__(self, spec: ModelSpec, uses_old_flux: bool, uses_history: bool):
        self.spec = spec
        self.p = spec.params
        f = spec.fields
        for c in f.velocity:
            if c not in kin.AXES:
                raise ModelError(f"velocity component '{c}' is not one of x, y, z")
        for c in f.shear:
            if c not in kin.SHEAR_BASIS:
                raise ModelError(f"shear component '{c}' is not one of {', '.join(kin.SHEAR_BASIS)}")
        unknown = set(spec.terms) - TERMS
        if unknown:
            raise ModelError(f"unknown term '{sorted(unknown)[0]}' (known: {', '.join(sorted(TERMS))})")
        if not f.velocity and spec.velocity_gradient is None:
            raise ModelError("a scene that does not solve the velocity must prescribe its gradient")
        if spec.stress_control and f.velocity:
            raise ModelError("stress control acts on a prescribed velocity gradient: the scene must not "
                             "solve the velocity")
        self.terms = self._acting_terms(spec)
        self.mesh = spec.mesh
        # UFL estimates degrees of 40-80 for sqrt(Delta), Delta^0.15 and the contact branch:
        # the nonlinear integrands are integrated at a fixed degree instead.
        q = spec.quadrature_degree or 2 * spec.degree
        self.dx = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": q})
        self.ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=spec.facet_tags,
                              metadata={"quadrature_degree": q})
        self.tdim = spec.mesh.topology.dim
        self._build_space()
        self.w = fem.Function(self.W, name="state")
        self.w1 = fem.Function(self.W, name="state_prev")
        self.w2 = fem.Function(self.W, name="state_prev2")
        m = self.mesh
        self.dt = fem.Constant(m, 1.0)
        self.c = [fem.Constant(m, 1.0), fem.Constant(m, -1.0), fem.Constant(m, 0.0)]
        self.b = [fem.Constant(m, 1.0), fem.Constant(m, 0.0)]
        self.time_new, self.time_old = 0.0, 0.0
        self._held()
        tests = self._tests()
        new, old = self.state(self.w), self.state(self.w1, old=True)
        rate = [self.c[0] * a + self.c[1] * b_ for a, b_ in zip(ufl.split(self.w), ufl.split(self.w1))]
        if uses_history:
            rate = [r + self.c[2] * h for r, h in zip(rate, ufl.split(self.w2))]
        rate = [r / self.dt for r in rate]
        residual = self._mass(new, rate, tests) - self._flux(new, tests, old=False, weight=self.b[0])
        if uses_old_flux:
            residual -= self._flux(old, tests, old=True, weight=self.b[1])
        if spec.stress_control:
            residual += self._stress_control(new, tests)
        self.residual = residual
        self.jacobian = ufl.derivative(residual, self.w)
        self.is_linear = self._structurally_linear() or not ufl.algorithms.expand_derivatives(
            ufl.derivative(self.jacobian, self.w)).integrals()
        self.bcs = self._velocity_bcs()
        self.set_time(0.0, 0.0)

    # ----- what the scene asked for, and what can act -----
    @staticmethod
    def _acting_terms(spec: ModelSpec) -> frozenset[str]:
        terms = frozenset(spec.terms)
        if not spec.fields.temperature and spec.T_a == 0.0:
            terms -= THERMAL_TERMS               # every such term carries a factor T_g
        if not spec.fields.density:
            terms -= {"compression_heating"}
        if not spec.fields.temperature:
            terms -= {"heat_diffusion", "compression_heating"}
        return terms

    def _structurally_linear(self) -> bool:
        """Linear in the unknowns: only v and u* solved, Delta, T_g, rho held, energy quadratic in u*.

        UFL cannot see this itself, since tr(u*) = 0 holds numerically but not symbolically.
        """
        f, p = self.spec.fields, self.p
        held = not (f.compression or f.temperature or f.density)
        return held and not self.has("dilatancy") and p.C_over_B == 0.0 and p.D3 == 0.0

    # ----- spaces -----
    def _build_space(self) -> None:
        f, k, cell = self.spec.fields, self.spec.degree, self.mesh.ufl_cell()
        if k < 1:
            raise ModelError(f"degree = {k} is out of range (allowed: degree >= 1)")

        def element(family: str, degree: int, n: int):
            if n == 1:
                return ufl.FiniteElement(family, cell, degree)
            return ufl.VectorElement(family, cell, degree, dim=n)

        blocks = {}
        if f.velocity:
            blocks["v"] = element("Lagrange", k, len(f.velocity))
        n_strain = len(f.shear) + f.compression
        if n_strain:
            blocks["strain"] = element("DG", k - 1, n_strain)   # stable pair: grad P_k in DG_(k-1)
        if f.temperature:
            diffusive = "heat_diffusion" in self.terms
            blocks["T"] = element("Lagrange", k, 1) if diffusive else element("DG", k - 1, 1)
        if f.density:
            blocks["rho"] = element("DG", k - 1, 1)
        if self.spec.stress_control:     # one value per cell: the sample is homogeneous
            blocks["control"] = element("DG", 0, len(self.spec.stress_control))
        if not blocks:
            raise ModelError("a scene must solve at least one field")
        self.blocks = list(blocks)
        self.W = function_space(self.mesh, ufl.MixedElement(list(blocks.values())))

    def block(self, name: str) -> int:
        """Index of a named block (v, strain, T, rho, control) in the mixed space."""
        return self.blocks.index(name)

    def _components(self, func_block, n: int) -> list:
        return [func_block] if n == 1 else [func_block[i] for i in range(n)]

    def _held(self) -> None:
        m, s = self.mesh, self.spec
        self.Delta_held = fem.Constant(m, float(s.Delta0))
        self.T_held = fem.Constant(m, float(s.T_a))
        self.T_ambient = fem.Constant(m, float(s.T_a))
        self.rho_held = fem.Constant(m, float(s.rho0))
        self.L_new = fem.Constant(m, np.zeros((3, 3)))
        self.L_old = fem.Constant(m, np.zeros((3, 3)))
        self.gravity = fem.Constant(m, np.array(s.gravity, dtype=float))
        self.traction_new = {k: fem.Constant(m, np.zeros(3)) for k in s.tractions}
        self.traction_old = {k: fem.Constant(m, np.zeros(3)) for k in s.tractions}
        self.control_target = [fem.Constant(m, 0.0) for _ in s.stress_control]

    def state(self, w: fem.Function, old: bool = False) -> State:
        """The physical fields of the time level stored in w."""
        f = self.spec.fields
        parts = dict(zip(self.blocks, ufl.split(w)))
        if f.velocity:
            comps = self._components(parts["v"], len(f.velocity))
            v = kin.velocity_vector(dict(zip(f.velocity, comps)))
            L = kin.gradient_3d(v, self.tdim)
        else:
            v = ufl.as_vector([0, 0, 0])
            L = self.L_old if old else self.L_new
            if "control" in parts:       # L = L_prescribed + sum_k c_k D_k
                n = len(self.spec.stress_control)
                L = L + sum(c * ufl.as_matrix(np.asarray(sc.gradient, dtype=float).tolist()) for c, sc in
                            zip(self._components(parts["control"], n), self.spec.stress_control))
        strain = self._components(parts["strain"], len(f.shear) + f.compression) if "strain" in parts else []
        shear = strain[: len(f.shear)]
        Delta = strain[-1] if f.compression else self.Delta_held
        T = parts["T"] if f.temperature else self.T_held
        rho = parts["rho"] if f.density else self.rho_held
        return State(v=v, L=L, shear=shear, Delta=Delta, T=T, rho=rho, shear_names=f.shear)

    def _tests(self) -> dict:
        f = self.spec.fields
        parts = dict(zip(self.blocks, ufl.TestFunctions(self.W)))
        tests = {}
        if f.velocity:
            comps = self._components(parts["v"], len(f.velocity))
            tests["v"] = kin.velocity_vector(dict(zip(f.velocity, comps)))
        if "strain" in parts:
            tests["strain"] = self._components(parts["strain"], len(f.shear) + f.compression)
        for name in ("T", "rho"):
            if name in parts:
                tests[name] = parts[name]
        if "control" in parts:
            tests["control"] = self._components(parts["control"], len(self.spec.stress_control))
        return tests

    # ----- constitutive pieces, each switchable -----
    def has(self, term: str) -> bool:
        """Whether a term acts in this model."""
        return term in self.terms

    def softening(self, st: State):
        return tr.alpha(st.T, st.rho, self.p) if self.has("softening") else 0

    def dilatancy(self, st: State):
        return tr.alpha1(st.T, st.rho, self.p) if self.has("dilatancy") else 0

    def elastic_stress(self, st: State):
        """pi = -dw/du of the material law."""
        return mat.elastic_stress(st.u, st.rho, self.p)

    def total_stress(self, st: State):
        """sigma = (1-alpha) pi + P_T I - alpha1 P_Delta u* - eta_g v* - zeta_g v_ll I (2c-2, 2c-2a)."""
        pi = self.elastic_stress(st)
        sigma = (1 - self.softening(st)) * pi
        I = ufl.Identity(3)
        if self.has("seismic_pressure"):
            sigma += mat.seismic_pressure(st.rho, st.T, self.p) * I
        if self.has("dilatancy"):
            sigma -= self.dilatancy(st) * ufl.tr(pi) / 3 * st.ustar
        if self.has("viscosity"):
            sigma -= tr.shear_viscosity(st.T, st.rho, self.p) * kin.shear_rate_tensor(st.L)
        if self.has("bulk_viscosity"):
            sigma -= tr.bulk_viscosity(st.T, st.rho, self.p) * ufl.tr(st.L) * I
        return sigma

    def _heating(self, st: State):
        """Viscous heating eta1 v_s^2 + zeta1 v_ll^2 (2c-4 divided by T_g)."""
        q = 0
        if self.has("viscosity"):
            vs = kin.shear_rate_tensor(st.L)
            q += tr.eta1(st.rho, self.p) * ufl.inner(vs, vs)
        if self.has("bulk_viscosity"):
            q += tr.zeta1(st.rho, self.p) * ufl.tr(st.L) ** 2
        return q

    # ----- the balance equations as M d_t y = F(y) -----
    def _mass(self, st: State, rate: list, tests: dict):
        """M d_t y, with d_t y the list of rates of the mixed blocks."""
        f, dx = self.spec.fields, self.dx
        r = dict(zip(self.blocks, rate))
        form = 0
        if f.velocity:
            vdot = kin.velocity_vector(dict(zip(f.velocity, self._components(r["v"], len(f.velocity)))))
            form += st.rho * ufl.inner(vdot, tests["v"]) * dx
        if "strain" in r:
            comps = self._components(r["strain"], len(f.shear) + f.compression)
            form += sum(c * q for c, q in zip(comps, tests["strain"])) * dx
        if f.temperature:
            form += st.rho * mat.granular_heat_coefficient(st.rho, self.p) * r["T"] * tests["T"] * dx
        if f.density:      # scaled by 1/rho0, like the other equations of order one
            form += r["rho"] / self.spec.rho0 * tests["rho"] * dx
        return form

    def _flux(self, st: State, tests: dict, old: bool, weight):
        """weight * F(y) of M d_t y = F(y), from the weak forms in GSH_MODEL.md."""
        f, dx, p = self.spec.fields, self.dx, self.p
        form = 0
        if f.velocity:   # int rho v_t.w = int sigma:grad w + int rho g.w + int_Gamma t.w
            w = tests["v"]
            form += ufl.inner(self.total_stress(st), kin.gradient_3d(w, self.tdim)) * dx
            if self.has("gravity"):
                form += st.rho * ufl.inner(self.gravity, w) * dx
            if self.spec.tractions:
                ds = self.ds
                tractions = self.traction_old if old else self.traction_new
                form += sum(ufl.inner(t, w) * ds(k) for k, t in tractions.items())
        one_minus_alpha = 1 - self.softening(st)
        vstar = kin.shear_rate_tensor(st.L)
        if f.shear:      # d_t u* = (1-alpha) v* - lambda T_g u* (2c-8), along each basis tensor
            for s, name, q in zip(st.shear, f.shear, tests["strain"]):
                B = ufl.as_matrix(kin.SHEAR_BASIS[name].tolist())
                rate = one_minus_alpha * ufl.inner(vstar, B)
                if self.has("shear_relaxation"):
                    rate -= tr.shear_relaxation(st.rho, p) * st.T * s
                form += rate * q * dx
        if f.compression:   # d_t Delta = -(1-alpha) v_ll + alpha1 u*:v* - lambda1 T_g Delta (2c-7xx)
            rate = -one_minus_alpha * ufl.tr(st.L)
            if self.has("dilatancy"):
                rate += self.dilatancy(st) * ufl.inner(st.ustar, vstar)
            if self.has("compression_relaxation"):
                rate -= tr.compression_relaxation(st.rho, p) * st.T * st.Delta
            form += rate * tests["strain"][-1] * dx
        if f.temperature:   # rho b d_t T = heating - R(T) + R(T_a) + div(kappa grad T) (2c-4)
            theta = tests["T"]
            source = self._heating(st) - tr.temperature_relaxation(st.T, st.rho, p) \
                + tr.temperature_relaxation(self.T_ambient, st.rho, p)
            if self.has("compression_heating"):
                rho_v = ufl.variable(st.rho)
                db = ufl.diff(mat.granular_heat_coefficient(rho_v, p), rho_v)
                source += st.rho**2 * db * st.T * ufl.tr(st.L)     # -T_g D(rho b)/Dt - s_g v_ll
            form += source * theta * dx
            if self.has("heat_diffusion"):
                form -= tr.conductivity(st.T, st.rho, p) * ufl.inner(ufl.grad(st.T), ufl.grad(theta)) * dx
        if f.density:       # d_t rho = -rho v_ll (2c-1, convection left out)
            form -= st.rho / self.spec.rho0 * ufl.tr(st.L) * tests["rho"] * dx
        return weight * form

    def _stress_control(self, st: State, tests: dict):
        """(S : sigma - target)/scale = 0 at the new time level, one equation per controlled mode."""
        sigma = self.total_stress(st)
        form = 0
        for sc, target, q in zip(self.spec.stress_control, self.control_target, tests["control"]):
            S = ufl.as_matrix(np.asarray(sc.stress, dtype=float).tolist())
            form += (ufl.inner(S, sigma) - target) / sc.scale * q * self.dx
        return form

    # ----- boundary and time-dependent data -----
    def _velocity_bcs(self) -> list:
        f, spec = self.spec.fields, self.spec
        bcs, self._bc_values = [], []
        if not spec.velocity_bcs:
            return bcs
        if spec.facet_tags is None:
            raise ModelError("velocity boundary conditions need facet markers on the mesh")
        Vblock = self.W.sub(self.block("v"))
        fdim = self.tdim - 1
        for bc in spec.velocity_bcs:
            if bc.component not in f.velocity:
                raise ModelError(f"boundary condition on v_{bc.component}, which the scene does not solve")
            i = f.velocity.index(bc.component)
            Vi = Vblock.sub(i) if len(f.velocity) > 1 else Vblock
            Vc, _ = Vi.collapse()
            g = fem.Function(Vc)
            facets = spec.facet_tags.find(bc.marker)
            dofs = fem.locate_dofs_topological((Vi, Vc), fdim, facets)
            bcs.append(fem.dirichletbc(g, dofs, Vi))
            self._bc_values.append((g, bc.value))
        return bcs

    def set_time(self, t_new: float, t_old: float) -> None:
        """Evaluate prescribed data (velocity gradient, tractions, boundary values) at both time levels."""
        s = self.spec
        self.time_new, self.time_old = t_new, t_old
        if s.velocity_gradient is not None:
            self.L_new.value[:] = s.velocity_gradient(t_new)
            self.L_old.value[:] = s.velocity_gradient(t_old)
        for k, t in s.tractions.items():
            self.traction_new[k].value[:] = t(t_new)
            self.traction_old[k].value[:] = t(t_old)
        for g, value in self._bc_values:
            g.x.array[:] = value(t_new)
        for const, sc in zip(self.control_target, s.stress_control):
            const.value = sc.target(t_new)

    def set_coefficients(self, dt: float, c: tuple, b: tuple) -> None:
        """Set the time step and the scheme's coefficients of this step."""
        self.dt.value = dt
        for const, val in zip(self.c, c):
            const.value = val
        for const, val in zip(self.b, b):
            const.value = val

    # ----- initial state -----
    def initial_state(self) -> None:
        """Interpolate the scene's initial fields into w, w1 and w2."""
        f, s = self.spec.fields, self.spec
        w = self.w
        w.x.array[:] = 0.0
        if "strain" in self.blocks:
            n_sh = len(f.shear)
            shear0 = s.shear0

            def strain0(x: np.ndarray) -> np.ndarray:
                vals = np.zeros((n_sh + f.compression, x.shape[1]))
                if shear0 is not None and n_sh:
                    vals[:n_sh] = shear0(x)
                if f.compression:
                    vals[-1] = s.Delta0
                return vals[0] if vals.shape[0] == 1 else vals
            w.sub(self.block("strain")).interpolate(strain0)
        if f.temperature:
            T0 = s.T_a if s.T0 is None else s.T0
            w.sub(self.block("T")).interpolate(lambda x: np.full(x.shape[1], T0))
        if f.density:
            w.sub(self.block("rho")).interpolate(lambda x: np.full(x.shape[1], s.rho0))
        w.x.scatter_forward()
        self.w1.x.array[:] = w.x.array
        self.w2.x.array[:] = w.x.array
