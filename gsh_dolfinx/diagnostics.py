"""Where a GSH state leaves the range the theory describes, and input that cannot describe a state.

Three things are watched cell by cell (in DG0, i.e. at cell midpoints), on every rank,
and reported on rank 0 with time and place:

- loss of contact: Delta <= 0, the grains are not compressed (tension or free fall);
  the energy is regularised there (material.contact_part), so the state stays finite
  but carries no elastic stress;
- Coulomb yield: the energy w_Delta is no longer convex (2b-3), seen as a negative
  smallest eigenvalue of its Hessian on symmetric strains (material.hessian_matrix,
  any energy), or without the Hessian as u_s/Delta > sqrt(2B/A) (exact for 2b-2);
  material.coulomb_yield_ratio (pi_s/P_Delta over sqrt(2A/B), 1 at the yield) is
  written out beside it; beyond the yield no static elastic state is stable;
- non-finite values anywhere in the solved state.

`StateMonitor.check(t)` is called by a scene each step or at output times; it
either records the crossing and continues, or raises `LimitCrossed`, a
timeint.StepFailure, so that the runner writes summary.json with status "failed"
and the message, and the CLI prints that one line and exits with code 1.

`check_density` and `check_mesh_file` are input checks, made before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from . import material as mat
from .compat import expression, function_space
from .model import GSHModel
from .params import Parameters
from .timeint import StepFailure
from .validation import ParameterError

ACTIONS = ("continue", "stop")
MAX_PLACES = 3          # cell midpoints quoted in a report


class LimitCrossed(StepFailure):
    """The state left the range the scene allows (yield crossed, contact lost, non-finite values)."""


def check_density(rho: float, p: Parameters, name: str = "rho0") -> str | None:
    """ParameterError unless rho_bar < rho < rho_cp (2b-4); a warning text if rho < rho_lp."""
    if not np.isfinite(rho) or not p.rho_bar < rho < p.rho_cp:
        raise ParameterError(f"'{name}' = {rho!r} kg/m^3 is out of range (allowed: rho_bar = "
                             f"{p.rho_bar:.6g} < {name} < rho_cp = {p.rho_cp:.6g}; B(rho) of 2b-4 "
                             f"vanishes at rho_bar and diverges at rho_cp)")
    if rho < p.rho_lp:
        return (f"'{name}' = {rho:.6g} kg/m^3 is below rho_lp = {p.rho_lp:.6g}: there is no stable "
                f"elastic state (the energy 2b-4 is not convex there); expect no static solution")
    return None


def _merge_msh(path: str) -> int:
    """Read a gmsh file into a new current gmsh model; its dimension (raises on a bad file)."""
    import gmsh
    gmsh.initialize()                     # harmless if gmsh is already running
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("gsh_mesh_file")
    gmsh.merge(str(path))
    return gmsh.model.getDimension()


def check_mesh_file(path: str, name: str = "mesh") -> None:
    """ParameterError unless path is a readable gmsh .msh file with cells in a physical group."""
    import gmsh
    allowed = "allowed: a gmsh .msh file whose cells are in a physical group"
    if not Path(path).is_file():
        raise ParameterError(f"'{name}' = '{path}': no such file ({allowed})")
    try:
        dim = _merge_msh(path)
        groups = gmsh.model.getPhysicalGroups(dim) if dim > 0 else []
    except Exception as err:              # gmsh raises a bare Exception with its message
        raise ParameterError(f"'{name}' = '{path}' cannot be read as a mesh: {err} ({allowed})") from None
    finally:
        gmsh.model.remove()
    if not groups:
        raise ParameterError(f"'{name}' = '{path}' has no cells in a physical group ({allowed})")


def read_mesh(path: str, comm: MPI.Comm):
    """The mesh of a gmsh file (checked with check_mesh_file first), read on rank 0 and distributed."""
    import gmsh
    from dolfinx.io import gmshio
    dim = comm.bcast(_merge_msh(path) if comm.rank == 0 else None, root=0)
    mesh, _, _ = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=dim)
    if comm.rank == 0:
        gmsh.model.remove()
    return mesh


@dataclass
class Crossing:
    """One kind of limit crossed at one check: when, in how many cells, and where the worst are."""

    kind: str
    time: float
    cells: int
    places: list            # cell midpoints (x, y, z) of the worst cells, at most MAX_PLACES
    worst: float            # the indicator's most extreme value

    def message(self) -> str:
        """One line for the log and for summary.json."""
        where = "; ".join("(" + ", ".join(f"{c:.4g}" for c in x) + ")" for x in self.places)
        return (f"{self.kind} at t = {self.time:.6g} s in {self.cells} cell(s), worst "
                f"{self.worst:.4g} at x = {where}")


@dataclass
class _Indicator:
    kind: str
    function: fem.Function
    expr: fem.Expression | None
    crossed: Callable[[np.ndarray], np.ndarray] | None     # None: written out, not watched
    worst_first: Callable[[np.ndarray], np.ndarray] | None  # sort key: most extreme first


@dataclass
class StateMonitor:
    """Cellwise watch on loss of contact, Coulomb yield (loss of convexity) and non-finite values."""

    model: GSHModel
    on_yield: str = "continue"
    on_contact_loss: str = "continue"
    hessian: bool = True
    log: Callable[[str], None] = print
    crossings: list = field(default_factory=list)

    def __post_init__(self) -> None:
        for name in ("on_yield", "on_contact_loss"):
            if getattr(self, name) not in ACTIONS:
                raise ParameterError(f"'{name}' = {getattr(self, name)!r} is not allowed "
                                     f"(allowed: {name} one of {', '.join(ACTIONS)})")
        m = self.model
        self.comm = m.mesh.comm
        st = m.state(m.w)
        dg0 = function_space(m.mesh, ufl.FiniteElement("DG", m.mesh.ufl_cell(), 0))
        self.n_owned = dg0.dofmap.index_map.size_local
        self.midpoints = dg0.tabulate_dof_coordinates()[: self.n_owned]
        self._was = {}
        self._zero = fem.Constant(m.mesh, 0.0)
        self.indicators = [
            self._scalar("loss of contact (Delta <= 0)", "contact_Delta", st.Delta, dg0,
                         lambda v: v <= 0.0, lambda v: v),
            # pi_s/P_Delta over sqrt(2A/B): reaches its maximum 1 at the yield and falls beyond
            # it (softening branch), so it is written out but cannot tell a crossing itself.
            self._scalar("", "yield_ratio", mat.coulomb_yield_ratio(st.u, st.rho, m.p), dg0, None, None)]
        if self.hessian:
            H = mat.hessian_matrix(st.u, st.rho, m.p)
            V6 = function_space(m.mesh, ufl.TensorElement("DG", m.mesh.ufl_cell(), 0, shape=(6, 6)))
            self._hessian = fem.Function(V6)
            self._hessian_expr = expression(H, V6)
            f = fem.Function(dg0, name="hessian_min_eig")
            self.indicators.append(_Indicator("Coulomb yield: energy not convex (Hessian eigenvalue < 0)",
                                              f, None, lambda v: v < 0.0, lambda v: v))
        else:
            # u_s/Delta > sqrt(2B/A) (2b-3): the convexity limit of the energy 2b-2 (C = D = 0)
            strain_ratio = mat.norm(st.ustar) / (st.Delta * np.sqrt(2.0 * m.p.B_over_A))
            self.indicators.append(self._scalar("Coulomb yield (u_s/Delta > sqrt(2B/A))", "strain_ratio",
                                                strain_ratio, dg0, lambda v: v > 1.0, lambda v: -v))

    def _scalar(self, kind: str, name: str, expr, V, crossed, key) -> _Indicator:
        f = fem.Function(V, name=name)
        # adding a zero Constant on the mesh gives an expression that UFL simplified to a number
        # (e.g. |u*| where no shear is solved) the mesh as its domain
        return _Indicator(kind, f, expression(expr + self._zero, V), crossed, key)

    def fields(self) -> dict:
        """Indicator Functions (DG0) for output.FieldWriter: {name: (function, 'DG0')}; call check first."""
        return {ind.function.name: (ind.function, "DG0") for ind in self.indicators}

    def evaluate(self) -> None:
        """Update every indicator Function from the current state model.w."""
        for ind in self.indicators:
            if ind.expr is not None:
                ind.function.interpolate(ind.expr)
        if self.hessian:
            self._hessian.interpolate(self._hessian_expr)
            h = self._hessian.x.array.reshape(-1, 6, 6)
            scale = np.max(np.abs(h), axis=(1, 2)) if h.size else np.zeros(0)
            lam = mat.smallest_eigenvalue(h) if h.size else np.zeros(0)
            # eigenvalues within round-off (1e-10 of the largest entry) of zero count as zero
            lam = np.where(np.abs(lam) <= 1e-10 * scale, 0.0, lam)
            self.indicators[-1].function.x.array[:] = lam
        for ind in self.indicators:
            ind.function.x.scatter_forward()

    def check_finite(self, t: float) -> None:
        """Raise LimitCrossed (on every rank) if the solved state holds NaN or Inf."""
        m = self.model
        n = m.W.dofmap.index_map.size_local * m.W.dofmap.index_map_bs
        bad = self.comm.allreduce(int(np.count_nonzero(~np.isfinite(m.w.x.array[:n]))), op=MPI.SUM)
        if bad:
            raise LimitCrossed(f"non-finite values in the state at t = {t:.6g} s ({bad} unknowns); run stopped")

    def check(self, t: float) -> list[Crossing]:
        """Evaluate, report each limit the first time it is crossed, stop if asked; returns this check's crossings."""
        self.check_finite(t)
        self.evaluate()
        found = []
        for ind in self.indicators:
            if ind.crossed is None:
                continue
            values = ind.function.x.array[: self.n_owned]
            mask = ind.crossed(values)
            order = np.argsort(ind.worst_first(values[mask]))[:MAX_PLACES]
            local = [(float(values[mask][i]), self.midpoints[mask][i].tolist()) for i in order]
            count = self.comm.allreduce(int(np.count_nonzero(mask)), op=MPI.SUM)
            if count == 0:
                self._was[ind.kind] = False
                continue
            gathered = [x for part in self.comm.allgather(local) for x in part]
            gathered.sort(key=lambda vx: float(ind.worst_first(np.array([vx[0]]))[0]))
            c = Crossing(ind.kind, t, count, [x for _, x in gathered[:MAX_PLACES]], gathered[0][0])
            found.append(c)
            if not self._was.get(ind.kind, False):          # newly crossed: report
                self.crossings.append(c)
                if self.comm.rank == 0:
                    self.log(f"diagnostics: {c.message()}")
            self._was[ind.kind] = True
        for c in found:
            option = "on_contact_loss" if c.kind.startswith("loss of contact") else "on_yield"
            if getattr(self, option) == "stop":
                raise LimitCrossed(f"{c.message()}; run stopped ({option} = stop)")
        return found

    def summary(self) -> dict:
        """Each crossing as first seen (a limit crossed again after a recovery counts again), for summary.json."""
        return {"crossings": [dict(kind=c.kind, time=c.time, cells=c.cells, places=c.places,
                                   worst=c.worst) for c in self.crossings]}
