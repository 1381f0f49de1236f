"""The few dolfinx calls whose names change after 0.5, kept in one place for a later port."""

from __future__ import annotations

import logging

import ufl
from dolfinx import fem

# Rank 0 compiles while the others wait; a cold compile of a large mixed form takes
# longer than dolfinx's default 10 s timeout on a loaded 2-core machine.
JIT_PARAMS = {"timeout": 600, "cffi_extra_compile_args": ["-O2", "-g0"]}

logging.getLogger("FFCX").setLevel(logging.WARNING)
logging.getLogger("UFL").setLevel(logging.WARNING)


def _below_warning(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.WARNING


def quiet_jit() -> None:
    """Silence the INFO lines the JIT's C build prints on every compilation.

    setuptools resets the root logger's level on each build, so a filter is used.
    """
    root = logging.getLogger()
    if _below_warning not in root.filters:
        root.addFilter(_below_warning)


def form(f: ufl.Form) -> fem.FormMetaClass:
    """Compile a UFL form (dolfinx 0.5: fem.form with jit_params)."""
    return fem.form(f, jit_params=JIT_PARAMS)


def function_space(mesh, element) -> fem.FunctionSpace:
    """A function space on an element (dolfinx 0.5: fem.FunctionSpace)."""
    return fem.FunctionSpace(mesh, element)


def expression(expr: ufl.core.expr.Expr, V: fem.FunctionSpace) -> fem.Expression:
    """A compiled expression at the interpolation points of V."""
    return fem.Expression(expr, V.element.interpolation_points(), jit_params=JIT_PARAMS)


def petsc_vec(u: fem.Function):
    """The PETSc vector behind a Function (0.5: u.vector; 0.9: u.x.petsc_vec)."""
    return u.vector
