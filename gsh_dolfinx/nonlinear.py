"""The nonlinear solve of one time step: petsc4py SNES, Newton with line search, MUMPS LU.

Options can be overridden under the prefix `gsh_` (e.g. `-gsh_snes_rtol 1e-12`,
`-gsh_ksp_type gmres -gsh_pc_type hypre`). When the residual is linear in the
unknowns the Jacobian is assembled once and its LU factorisation reused, and SNES
does a single linear solve per step (`ksponly`).

Bounds: `bound_below(dofs, 0.0)` keeps some unknowns (the granular temperature) from
going negative. SNES then solves the variational inequality T_g >= 0 with the
reduced-space active-set Newton method `vinewtonrsls`: where the unconstrained
Newton step would make T_g < 0 the bound becomes active and T_g = 0 exactly there
(the physical elastic limit), instead of a negative temperature or a failed solve.
`-gsh_snes_type newtonls` on the command line, or options={"snes_type": "newtonls"},
switches the bound off.

The defaults and a caller's `options` are put into PETSc's global options database
only for the moment of `setFromOptions` and removed again, so one solver's settings
(e.g. `ksponly` of a linear model) never leak into the next solver of the process;
what the user gave on the command line stays there and wins.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import dolfinx.fem.petsc as fem_petsc
import numpy as np
from dolfinx import fem
from petsc4py import PETSc

from .compat import form, petsc_vec

PREFIX = "gsh_"
VI_TYPE = "vinewtonrsls"

DEFAULTS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",
    "snes_rtol": 1e-10,
    "snes_atol": 1e-300,      # > 0 so that an exactly zero residual (a state at rest) is converged
    "snes_stol": 1e-14,
    "snes_max_it": 25,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}


@dataclass
class SolveStats:
    """Iteration counts of one nonlinear solve."""

    converged: bool
    reason: int
    snes_its: int
    ksp_its: int


def block_dofs(W: fem.FunctionSpace, block: int) -> np.ndarray:
    """Owned local indices (into the mixed Function's array) of one scalar block of a mixed space.

    Read from the sub-space's dofmap rather than by collapsing it: dolfinx 0.5 crashes
    collapsing a sub-space on a rank that holds no cells.
    """
    sub = W.sub(block)
    if sub.dofmap.bs != 1 or len(sub.element.value_shape) != 0:
        raise ValueError("block_dofs takes a scalar block")
    dofs = np.unique(np.asarray(sub.dofmap.list.array, dtype=np.int32))
    n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
    return dofs[dofs < n_owned]


class NonlinearSolver:
    """SNES on F(w) = 0 with Jacobian dF/dw, one Function for the whole mixed state."""

    def __init__(self, residual, jacobian, w: fem.Function, bcs: list, linear: bool,
                 options: dict | None = None):
        self.w, self.bcs, self.linear = w, bcs, linear
        self.L, self.a = form(residual), form(jacobian)
        self.b = fem_petsc.create_vector(self.L)
        self.A = fem_petsc.create_matrix(self.a)
        self.x = petsc_vec(w).copy()
        self._jacobian_ready = False
        self._settings = dict(DEFAULTS, **({"snes_type": "ksponly"} if linear else {}), **(options or {}))
        self._explicit_type = (options or {}).get("snes_type")     # a caller's choice, kept by bound_below
        self.lower: PETSc.Vec | None = None       # variable bounds, once bound_below is called
        self.upper: PETSc.Vec | None = None
        self.snes = PETSc.SNES().create(w.function_space.mesh.comm)
        self.snes.setOptionsPrefix(PREFIX)
        self.snes.setFunction(self._residual, self.b)
        self.snes.setJacobian(self._jacobian, self.A)
        self._configure()

    @contextmanager
    def _options(self):
        """This solver's defaults and options in PETSc's database, under the command line's, while PETSc reads them.

        Some are read only when the solver is set up inside SNESSolve (fieldsplit sub-solvers,
        MUMPS controls), so solve() holds them too; afterwards they are removed again.
        """
        opts = PETSc.Options()
        inserted = []
        for key, value in self._settings.items():
            if not opts.hasName(PREFIX + key):       # command-line options win
                opts[PREFIX + key] = value
                inserted.append(PREFIX + key)
        try:
            yield
        finally:
            for name in inserted:
                opts.delValue(name)

    def _configure(self) -> None:
        """Apply defaults and options under the command line's, without leaving them in the database."""
        with self._options():
            self.snes.setFromOptions()
            self.snes.getKSP().setFromOptions()

    def bound_below(self, dofs: np.ndarray, value: float = 0.0) -> bool:
        """Keep the unknowns at these owned local indices >= value (SNES VI); False if not applied.

        Not applied to a linear (ksponly) solve, nor when a SNES type that is not a VI
        solver was chosen on the command line or in the caller's options.
        """
        if self.linear:
            return False
        if self.lower is None:
            chosen = self._explicit_type
            if PETSc.Options().hasName(PREFIX + "snes_type"):
                chosen = PETSc.Options().getString(PREFIX + "snes_type")
            if chosen is not None and not chosen.startswith("vi"):
                return False
            self._settings["snes_type"] = VI_TYPE
            self._configure()
            self.snes.setConvergenceTest(self._converged)
            self.lower = self.x.duplicate()
            self.lower.set(PETSc.NINFINITY)
            self.upper = self.x.duplicate()
            self.upper.set(PETSc.INFINITY)
        with self.lower.localForm() as lo:
            lo.array[np.asarray(dofs, dtype=np.int32)] = value
        self.snes.setVariableBounds(self.lower, self.upper)
        return True

    def _converged(self, snes: PETSc.SNES, it: int, norms: tuple) -> int:
        """PETSc's default test, with the step-length test that the VI solvers leave out.

        Without it a state already converged to round-off (a steady state) can never meet
        rtol times its own round-off-sized first residual, and the step is rejected.
        """
        xnorm, ynorm, fnorm = norms
        rtol, atol, stol, max_it = snes.getTolerances()
        R = PETSc.SNES.ConvergedReason
        if it == 0:
            self._fnorm0 = fnorm
        if not np.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if fnorm <= atol:
            return R.CONVERGED_FNORM_ABS
        if it > 0 and fnorm <= rtol * self._fnorm0:
            return R.CONVERGED_FNORM_RELATIVE
        if it > 0 and ynorm <= stol * xnorm:
            return R.CONVERGED_SNORM_RELATIVE
        if it >= max_it:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _update(self, x: PETSc.Vec) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        x.copy(petsc_vec(self.w))
        petsc_vec(self.w).ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _residual(self, snes, x, b) -> None:
        self._update(x)
        with b.localForm() as b_local:
            b_local.set(0.0)
        fem_petsc.assemble_vector(b, self.L)
        fem_petsc.apply_lifting(b, [self.a], bcs=[self.bcs], x0=[x], scale=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(b, self.bcs, x, -1.0)

    def _jacobian(self, snes, x, A, P) -> None:
        if self.linear and self._jacobian_ready:
            return                                  # same matrix: PETSc keeps the factorisation
        self._update(x)
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, self.a, bcs=self.bcs)
        A.assemble()
        self._jacobian_ready = True

    def invalidate_jacobian(self) -> None:
        """Force reassembly (a linear system whose coefficients, e.g. dt, changed)."""
        self._jacobian_ready = False

    def solve(self) -> SolveStats:
        """Solve from the current content of w as initial guess; w holds the result if converged."""
        petsc_vec(self.w).copy(self.x)
        if self.lower is not None:                 # a VI solver needs a feasible initial guess
            self.x.pointwiseMax(self.x, self.lower)
        with self._options():                 # sub-solvers read theirs at setup
            self.snes.solve(None, self.x)
        reason = self.snes.getConvergedReason()
        stats = SolveStats(reason > 0, reason, self.snes.getIterationNumber(),
                           self.snes.getLinearSolveIterations())
        if stats.converged:
            self._update(self.x)
        return stats


def bound_temperature(solver: NonlinearSolver, model) -> bool:
    """T_g >= 0 on the solved temperature block of a GSHModel (no-op if T_g is held or linear)."""
    if "T" not in model.blocks:
        return False
    return solver.bound_below(block_dofs(model.W, model.block("T")), 0.0)
