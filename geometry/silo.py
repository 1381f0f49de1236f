"""gmsh builder of a silo's cross-section: the right half, axis x = 0 to the wall x = half_width."""

from __future__ import annotations

import gmsh
from mpi4py import MPI

from .builders import _finish, _start

# Facet markers of the silo.
SILO = {"axis": 1, "wall": 2, "bottom": 3, "top": 4}


def silo(comm: MPI.Comm, half_width: float, height: float, size: float):
    """Rectangle [0, half_width] x [0, height] of structured triangles of about `size`; sides marked."""
    for name, value in (("half_width", half_width), ("height", height), ("size", size)):
        if not value > 0:
            raise ValueError(f"{name} = {value} is out of range (allowed: {name} > 0)")
    nx, ny = max(1, round(half_width / size)), max(1, round(height / size))
    _start()
    if comm.rank == 0:
        geo = gmsh.model.geo
        pts = [geo.addPoint(*xy, 0) for xy in ((0, 0), (half_width, 0), (half_width, height), (0, height))]
        bottom, wall, top, axis = (geo.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4))
        surface = geo.addPlaneSurface([geo.addCurveLoop([bottom, wall, top, axis])])
        for line, n in ((bottom, nx), (top, nx), (wall, ny), (axis, ny)):
            geo.mesh.setTransfiniteCurve(line, n + 1)
        geo.mesh.setTransfiniteSurface(surface)
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surface], 1)
        for line, name in ((axis, "axis"), (wall, "wall"), (bottom, "bottom"), (top, "top")):
            gmsh.model.addPhysicalGroup(1, [line], SILO[name])
        gmsh.model.mesh.generate(2)
    return _finish(comm, 2)
