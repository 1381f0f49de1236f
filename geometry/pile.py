"""gmsh builder of a sand pile's cross-section: the right half of a wedge (or a cone in r-z)."""

from __future__ import annotations

import math

import gmsh
from mpi4py import MPI

from .builders import _finish, _start

# Facet markers of the pile: symmetry axis x = 0, base y = 0, free slope.
PILE = {"axis": 1, "base": 3, "slope": 4}


def pile(comm: MPI.Comm, radius: float, angle_deg: float, size: float):
    """Triangle (0,0)-(radius,0)-(0,radius tan(angle)) of triangles of about `size`; sides marked."""
    if not radius > 0:
        raise ValueError(f"radius = {radius} is out of range (allowed: radius > 0)")
    if not 0 < angle_deg < 60:
        raise ValueError(f"angle_deg = {angle_deg} is out of range (allowed: 0 < angle_deg < 60)")
    if not 0 < size <= radius:
        raise ValueError(f"size = {size} is out of range (allowed: 0 < size <= radius)")
    height = radius * math.tan(math.radians(angle_deg))
    _start()
    if comm.rank == 0:
        geo = gmsh.model.geo
        p0, p1, p2 = geo.addPoint(0, 0, 0, size), geo.addPoint(radius, 0, 0, size), geo.addPoint(0, height, 0, size)
        base, slope, axis = geo.addLine(p0, p1), geo.addLine(p1, p2), geo.addLine(p2, p0)
        surface = geo.addPlaneSurface([geo.addCurveLoop([base, slope, axis])])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surface], 1)
        gmsh.model.addPhysicalGroup(1, [axis], PILE["axis"])
        gmsh.model.addPhysicalGroup(1, [base], PILE["base"])
        gmsh.model.addPhysicalGroup(1, [slope], PILE["slope"])
        gmsh.model.mesh.generate(2)
    return _finish(comm, 2)
