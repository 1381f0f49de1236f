"""gmsh builder of a granular layer under a strip load: the right half, refined under the load."""

from __future__ import annotations

import gmsh
from mpi4py import MPI

from .builders import _finish, _start

# Facet markers of the layer: the top is split into the loaded strip 0 <= x <= load_width and the rest.
LAYER = {"axis": 1, "side": 2, "bottom": 3, "top": 4, "load": 5}


def layer(comm: MPI.Comm, half_width: float, depth: float, load_width: float, size: float, size_min: float):
    """Rectangle [0, half_width] x [0, depth], triangles from size_min at the load to size far away."""
    for name, value in (("half_width", half_width), ("depth", depth), ("load_width", load_width),
                        ("size", size), ("size_min", size_min)):
        if not value > 0:
            raise ValueError(f"{name} = {value} is out of range (allowed: {name} > 0)")
    if not load_width < half_width:
        raise ValueError(f"load_width = {load_width} is out of range (allowed: load_width < half_width)")
    if not size_min <= size:
        raise ValueError(f"size_min = {size_min} is out of range (allowed: size_min <= size = {size})")
    _start()
    if comm.rank == 0:
        geo = gmsh.model.geo
        xy = ((0, 0), (half_width, 0), (half_width, depth), (load_width, depth), (0, depth))
        pts = [geo.addPoint(x, y, 0, size) for x, y in xy]
        bottom, side, top, load, axis = (geo.addLine(pts[i], pts[(i + 1) % 5]) for i in range(5))
        surface = geo.addPlaneSurface([geo.addCurveLoop([bottom, side, top, load, axis])])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surface], 1)
        for line, name in ((axis, "axis"), (side, "side"), (bottom, "bottom"), (top, "top"), (load, "load")):
            gmsh.model.addPhysicalGroup(1, [line], LAYER[name])
        field = gmsh.model.mesh.field
        dist = field.add("Distance")
        field.setNumbers(dist, "PointsList", [pts[4], pts[3]])
        thr = field.add("Threshold")
        field.setNumber(thr, "InField", dist)
        field.setNumber(thr, "SizeMin", size_min)
        field.setNumber(thr, "SizeMax", size)
        field.setNumber(thr, "DistMin", load_width)
        field.setNumber(thr, "DistMax", 0.5 * depth)
        field.setAsBackgroundMesh(thr)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.model.mesh.generate(2)
    return _finish(comm, 2)
