"""The nonlinear solve of one time step: petsc4py SNES, Newton with line search, MUMPS LU.

Options can be overridden under the prefix `gsh_` (e.g. `-gsh_snes_rtol 1e-12`,
`-gsh_ksp_type gmres -gsh_pc_type hypre`). When the residual is linear in the
unknowns the Jacobian is assembled once and its LU factorisation reused, and SNES
does a single linear solve per step (`ksponly`).
"""

from __future__ import annotations

from dataclasses import dataclass

import dolfinx.fem.petsc as fem_petsc
from dolfinx import fem
from petsc4py import PETSc

from .compat import form, petsc_vec

PREFIX = "gsh_"

DEFAULTS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",
    "snes_rtol": 1e-10,
    "snes_atol": 0.0,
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
        opts = PETSc.Options()
        settings = dict(DEFAULTS, **({"snes_type": "ksponly"} if linear else {}), **(options or {}))
        for key, value in settings.items():
            if not opts.hasName(PREFIX + key):       # command-line options win
                opts[PREFIX + key] = value
        self.snes = PETSc.SNES().create(w.function_space.mesh.comm)
        self.snes.setOptionsPrefix(PREFIX)
        self.snes.setFunction(self._residual, self.b)
        self.snes.setJacobian(self._jacobian, self.A)
        self.snes.setFromOptions()
        self.snes.getKSP().setFromOptions()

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
        self.snes.solve(None, self.x)
        reason = self.snes.getConvergedReason()
        stats = SolveStats(reason > 0, reason, self.snes.getIterationNumber(),
                           self.snes.getLinearSolveIterations())
        if stats.converged:
            self._update(self.x)
        return stats
