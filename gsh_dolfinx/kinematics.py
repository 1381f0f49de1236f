"""Kinematics on 1D, 2D and 3D meshes, always in 3 x 3 tensors.

A mesh of dimension d < 3 describes a state uniform along the missing axes: the
velocity gradient has zero columns there (plane strain in 2D, plane waves in 1D).
The deviatoric elastic strain is stored by its components in an orthonormal basis
of traceless symmetric tensors, so u_s^2 is the sum of their squares and a scene
solves only the components its symmetry lets vary.
"""

from __future__ import annotations

import numpy as np
import ufl

AXES = ("x", "y", "z")


def _sym(i: int, j: int) -> np.ndarray:
    E = np.zeros((3, 3))
    E[i, j] = E[j, i] = 1.0
    return E / np.sqrt(2.0)


SHEAR_BASIS: dict[str, np.ndarray] = {
    "xy": _sym(0, 1),
    "xz": _sym(0, 2),
    "yz": _sym(1, 2),
    "xx-yy": np.diag([1.0, -1.0, 0.0]) / np.sqrt(2.0),
    "2zz-xx-yy": np.diag([-1.0, -1.0, 2.0]) / np.sqrt(6.0),
}


def shear_components_of(tensor: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Components of the deviator of a 3x3 array along the named basis tensors."""
    t = np.asarray(tensor, dtype=float)
    dev = t - np.trace(t) / 3 * np.eye(3)
    return np.array([np.sum(dev * SHEAR_BASIS[n]) for n in names])


def deviatoric_tensor(components, names: tuple[str, ...]) -> ufl.core.expr.Expr:
    """u* = sum_k s_k B_k from components s_k (UFL scalars) along the named basis tensors."""
    if not names:
        return ufl.as_matrix(np.zeros((3, 3)).tolist())
    return sum(c * ufl.as_matrix(SHEAR_BASIS[n].tolist()) for c, n in zip(components, names))


def velocity_vector(components: dict[str, ufl.core.expr.Expr]) -> ufl.core.expr.Expr:
    """The 3-vector whose named Cartesian components are given (the others zero)."""
    return ufl.as_vector([components.get(a, 0) for a in AXES])


def gradient_3d(f: ufl.core.expr.Expr, tdim: int) -> ufl.core.expr.Expr:
    """3 x 3 gradient of a 3-vector field on a tdim-dimensional mesh (zero along missing axes)."""
    g = ufl.grad(f)
    return ufl.as_matrix([[g[i, j] if j < tdim else 0 for j in range(3)] for i in range(3)])


def shear_rate_tensor(L: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """v* = dev sym(grad v)."""
    vij = ufl.sym(L)
    return vij - ufl.tr(vij) / 3 * ufl.Identity(3)
