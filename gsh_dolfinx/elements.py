"""Homogeneous element tests: one cell per rank, the velocity gradient prescribed, the GSH forms unchanged.

A homogeneous sample (simple shear, triaxial, rapid flow at one rate) has no spatial
structure: the velocity is not solved, its gradient L(t) is prescribed
(ModelSpec.velocity_gradient), and the strain, T_g (and rho) blocks are DG0 on a
mesh of identical cells, one per rank (degree = 1; see sample_mesh). The residual is the same as in any other scene, so these
tests check the local part of the equations (2c-2, 2c-4, 2c-7xx, 2c-8) against the
closed forms of theory.py. A cell value is the mean over all cells' DG0 values,
reduced over ranks, so every rank reads the same numbers.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.mesh import Mesh, create_unit_interval
from mpi4py import MPI

from . import theory as th
from . import transport as tr
from .compat import expression, function_space
from .model import Fields, GSHModel, ModelSpec, StressControl
from .output import FieldWriter
from .params import Parameters
from .timeint import TimeStepper, scheme

SHEAR_FIELDS = Fields(shear=("xy",), compression=True, temperature=True)
SHEAR_TERMS = frozenset({"softening", "dilatancy", "shear_relaxation", "compression_relaxation",
                         "viscosity", "seismic_pressure"})
CELL_QUANTITIES = ("T_g", "u_s", "Delta", "P", "sigma_s", "u_xy", "sigma_xy")
OUTPUT_FIELDS = ("P", "sigma_s", "u_s", "Delta", "T_g")


def sample_mesh(comm: MPI.Comm) -> Mesh:
    """The unit interval with one cell per rank: every cell holds the same homogeneous sample.

    One cell in all would leave a rank without cells, and dolfinx 0.5 crashes collapsing a
    sub-space there (which the engine does to bound T_g). The cells are independent copies
    (DG0 unknowns, no coupling), so results are identical on any number of ranks.
    """
    return create_unit_interval(comm, comm.size)


def simple_shear(gamma_dot: Callable[[float], float]) -> Callable[[float], np.ndarray]:
    """L(t) of simple shear v_x = gamma_dot(t) y: L = [[0, gamma_dot, 0], [0, 0, 0], [0, 0, 0]]."""
    def L(t: float) -> np.ndarray:
        g = np.zeros((3, 3))
        g[0, 1] = gamma_dot(t)
        return g
    return L


def shear_rate(gamma_dot: float) -> float:
    """v_s = |v*| of simple shear at rate gamma_dot (= |gamma_dot|/sqrt 2)."""
    return abs(gamma_dot) / math.sqrt(2.0)


def gamma_dot_of(v_s: float) -> float:
    """Simple-shear rate gamma_dot giving the shear rate v_s."""
    return math.sqrt(2.0) * v_s


def relaxation_times(v_s: float, rho: float, p: Parameters) -> dict[str, float]:
    """Linear relaxation times at the steady T_g of v_s: u* 1/(lambda T), Delta 1/(lambda1 T), T_g (for step sizes)."""
    T = th.steady_temperature(v_s, 0.0, rho, p)
    dR = tr.gamma0(rho, p) + 2.0 * tr.gamma1(rho, p) * T          # d/dT of R(T) = gamma0 T + gamma1 T^2
    return dict(shear=1.0 / (th.lam(rho, p) * T), compression=1.0 / (th.lam1(rho, p) * T),
                temperature=rho * th.b(rho, p) / dR)


def hypoplastic_Lambda(v_s: float, rho: float, p: Parameters) -> float:
    """Lambda = lambda T_g/v_s at the steady T_g, = lambda sqrt(eta1/gamma1)/h with h^2 = 1 + gamma0/(gamma1 T_g) (3b-3)."""
    return th.lam(rho, p) * th.steady_temperature(v_s, 0.0, rho, p) / v_s


def homogeneous_model(comm: MPI.Comm, p: Parameters, L: Callable[[float], np.ndarray], pressure: float,
                      T0: float, shear0: float | tuple[float, ...] = 0.0, integrator: str = "bdf2", rho: float | None = None,
                      fields: Fields = SHEAR_FIELDS, terms: frozenset[str] = SHEAR_TERMS,
                      T_a: float = 0.0, stress_control: tuple[StressControl, ...] = ()) -> GSHModel:
    """A homogeneous GSH model from an isotropic prestress P_Delta = pressure, T_g = T0, u* components shear0."""
    rho = p.rho_ref if rho is None else rho
    n_shear = len(fields.shear)
    shear0 = tuple(np.atleast_1d(shear0)) + (0.0,) * n_shear
    spec = ModelSpec(
        mesh=sample_mesh(comm), fields=fields, terms=terms, params=p, rho0=rho,
        Delta0=th.isotropic_compression(pressure, rho, p), T_a=T_a, degree=1, T0=T0,
        shear0=lambda x: np.vstack([np.full(x.shape[1], shear0[k]) for k in range(n_shear)]),
        velocity_gradient=L, stress_control=list(stress_control))
    s = scheme(integrator)
    model = GSHModel(spec, s.uses_old_flux, s.uses_history)
    model.initial_state()
    return model


def cell_expressions(model: GSHModel) -> dict[str, ufl.core.expr.Expr]:
    """The cell quantities as UFL: T_g, u_s, Delta, P = tr(sigma)/3, sigma_s = |sigma*|, u*_xy, sigma_xy."""
    st = model.state(model.w)
    sigma = model.total_stress(st)
    dev = ufl.dev(sigma)
    xy = ufl.as_matrix(np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]]).tolist()) / math.sqrt(2.0)
    return dict(T_g=st.T, u_s=ufl.sqrt(ufl.inner(st.ustar, st.ustar)), Delta=st.Delta,
                P=ufl.tr(sigma) / 3, sigma_s=ufl.sqrt(ufl.inner(dev, dev)),
                u_xy=ufl.inner(st.ustar, xy), sigma_xy=sigma[0, 1])


class CellProbe:
    """Reads the homogeneous state: the mean over cells of CELL_QUANTITIES, identical on every rank."""

    def __init__(self, model: GSHModel, extra: dict[str, ufl.core.expr.Expr] | None = None):
        mesh = model.mesh
        exprs = dict(cell_expressions(model), **(extra or {}))
        self.names = list(exprs)
        V = function_space(mesh, ufl.VectorElement("DG", mesh.ufl_cell(), 0, dim=len(exprs)))
        self.values = fem.Function(V)
        self.expr = expression(ufl.as_vector(list(exprs.values())), V)   # one compiled kernel
        self.comm = mesh.comm
        self.n_local = mesh.topology.index_map(mesh.topology.dim).size_local
        self.n_cells = self.comm.allreduce(self.n_local, op=MPI.SUM)

    def __call__(self) -> dict[str, float]:
        """The current cell values by name."""
        self.values.interpolate(self.expr)
        local = self.values.x.array[: self.n_local * len(self.names)].reshape(-1, len(self.names)).sum(axis=0)
        total = self.comm.allreduce(local, op=MPI.SUM) / self.n_cells
        return dict(zip(self.names, total.tolist()))


def field_writer(model: GSHModel, out_dir: Path) -> FieldWriter:
    """XDMF/HDF5 writer of the DG0 fields P, sigma_s, u_s, Delta, T_g of the cell."""
    exprs = cell_expressions(model)
    return FieldWriter(model.mesh, out_dir, {name: (exprs[name], "DG0") for name in OUTPUT_FIELDS})


def settle(stepper: TimeStepper, dt: float, t_end: float, growth: float = 1.3,
           on_step: Callable[[float, int], None] | None = None) -> int:
    """Run to t_end with steps growing geometrically from dt (steady states of BE/BDF2 are exact for any dt).

    For BDF2 keep growth below 1 + sqrt 2 (zero stability of the variable-step formula).
    """
    steps = 0
    while stepper.t < t_end * (1 - 1e-12):
        h = min(dt, t_end - stepper.t)
        stepper.run(stepper.t + h, h, on_step=on_step)
        dt *= growth
        steps += 1
    return steps


def time_stepper(model: GSHModel, integrator: str) -> TimeStepper:
    """A TimeStepper for a homogeneous model."""
    return TimeStepper(model, scheme(integrator))


def relative_errors(measured: dict[str, float], expected: th.CriticalState) -> dict[str, float]:
    """|measured/expected - 1| for T_g, u_s, Delta, P, sigma_s."""
    return {k: abs(measured[k] / getattr(expected, k) - 1.0) for k in ("T_g", "u_s", "Delta", "P", "sigma_s")}
