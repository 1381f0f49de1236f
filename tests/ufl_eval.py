"""Evaluate UFL expressions at a single point, for pointwise tests of the material law.

The operands (strain, density, temperature, ...) are `fem.Constant`s on a one-cell
mesh. All outputs of interest are packed into one vector-valued `fem.Expression`,
so each set of outputs costs one JIT compile; evaluating it again after changing
the Constants' values reuses the compiled kernel (a kernel depends on the form,
not on Constant values), so sweeping thousands of points is cheap.

    ev = PointEvaluator({"u": (3, 3), "rho": ()},
                        lambda u, rho: {"pi": material.elastic_stress(u, rho, p)})
    ev(u=np.eye(3) * -1e-3, rho=1500.0)["pi"]   # -> (3, 3) numpy array
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI


class PointEvaluator:
    """Compile `build(**constants)` (a dict name -> UFL expression) once; evaluate for given values."""

    def __init__(self, shapes: Mapping[str, tuple], build: Callable[..., Mapping[str, ufl.core.expr.Expr]]):
        # One interval cell on this rank only: the tests are serial, and COMM_SELF keeps
        # the JIT from waiting for other ranks.
        self.mesh = mesh.create_unit_interval(MPI.COMM_SELF, 1)
        self.constants = {name: fem.Constant(self.mesh, np.zeros(shape, dtype=np.float64))
                          for name, shape in shapes.items()}
        outputs = build(**self.constants)
        self._layout = []           # (name, shape, offset)
        components = []
        for name, expr in outputs.items():
            expr = ufl.as_ufl(expr)
            shape = expr.ufl_shape
            self._layout.append((name, shape, len(components)))
            for index in np.ndindex(*shape):
                components.append(expr[index] if shape else expr)
        self.size = len(components)
        self._expression = fem.Expression(ufl.as_vector(components), np.array([[0.5]]))
        self._cells = np.zeros(1, dtype=np.int32)

    def set(self, **values) -> None:
        for name, value in values.items():
            constant = self.constants[name]
            constant.value = np.asarray(value, dtype=np.float64).reshape(constant.value.shape)

    def __call__(self, **values) -> dict[str, np.ndarray]:
        """Set the Constants named in `values` (others keep their last value) and evaluate."""
        self.set(**values)
        flat = self._expression.eval(self._cells).reshape(-1)
        out = {}
        for name, shape, offset in self._layout:
            n = int(np.prod(shape)) if shape else 1
            block = flat[offset:offset + n]
            out[name] = block.reshape(shape).copy() if shape else float(block[0])
        return out
