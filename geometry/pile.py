"""gmsh builder of a sand pile's cross-section: the right half of a wedge (or a cone in r-z)."""

from __future__ import annotations

import math

import gmsh
from mpi4py import MPI

from .builders import _finish, _start

# Facet markers of the pile: symmetry axis x = 0, base y = 0, free slope.
PILE = {"axis": 1, "base": 3, "slope": 4}
HISTORIES = ("point_source", "rain")


def pile(comm: MPI.Comm, radius: float, angle_deg: float, size: float, stages: int = 1,
         history: str = "point_source"):
    """Triangle (0,0)-(radius,0)-(0,radius tan(angle)) of triangles of about `size`; sides marked.

    With stages > 1 the triangle is cut into the parts added at each construction stage,
    cell-tagged 1..stages: point_source = nested piles of radius radius k/stages (cuts
    parallel to the slope), rain = horizontal layers of height H/stages.
    """
    if not radius > 0:
        raise ValueError(f"radius = {radius} is out of range (allowed: radius > 0)")
    if not 0 < angle_deg < 60:
        raise ValueError(f"angle_deg = {angle_deg} is out of range (allowed: 0 < angle_deg < 60)")
    if not 0 < size <= radius:
        raise ValueError(f"size = {size} is out of range (allowed: 0 < size <= radius)")
    if stages < 1 or history not in HISTORIES:
        raise ValueError(f"stages = {stages}, history = {history!r} are out of range "
                         f"(allowed: stages >= 1, history one of {', '.join(HISTORIES)})")
    height = radius * math.tan(math.radians(angle_deg))
    _start()
    if comm.rank == 0:
        geo = gmsh.model.geo
        if history == "point_source":
            # axis points (0, H k/N) and base points (R k/N, 0); stage k lies between slopes k-1 and k
            # cells no larger than a quarter of the height of the pile they first belong to
            local = [min(size, height * max(k, 1) / (4 * stages)) for k in range(stages + 1)]
            axis_pts = [geo.addPoint(0, height * k / stages, 0, local[k]) for k in range(stages + 1)]
            base_pts = [axis_pts[0]] + [geo.addPoint(radius * k / stages, 0, 0, local[k])
                                        for k in range(1, stages + 1)]
            cuts = [None] + [geo.addLine(base_pts[k], axis_pts[k]) for k in range(1, stages + 1)]
            base = [geo.addLine(base_pts[k - 1], base_pts[k]) for k in range(1, stages + 1)]
            axis = [geo.addLine(axis_pts[k], axis_pts[k - 1]) for k in range(1, stages + 1)]
            surfaces = [geo.addPlaneSurface([geo.addCurveLoop([base[0], cuts[1], axis[0]])])]
            for k in range(2, stages + 1):
                loop = geo.addCurveLoop([base[k - 1], cuts[k], axis[k - 1], -cuts[k - 1]])
                surfaces.append(geo.addPlaneSurface([loop]))
            slope = [cuts[stages]]
        else:
            # layer k between heights H (k-1)/N and H k/N
            axis_pts = [geo.addPoint(0, height * k / stages, 0, size) for k in range(stages + 1)]
            side_pts = [geo.addPoint(radius * (1 - k / stages), height * k / stages, 0, size)
                        for k in range(stages)] + [axis_pts[stages]]
            levels = [geo.addLine(axis_pts[k], side_pts[k]) for k in range(stages)]
            sides = [geo.addLine(side_pts[k - 1], side_pts[k]) for k in range(1, stages + 1)]
            axis = [geo.addLine(axis_pts[k], axis_pts[k - 1]) for k in range(1, stages + 1)]
            surfaces = []
            for k in range(1, stages + 1):
                edges = [levels[k - 1], sides[k - 1]] + ([-levels[k]] if k < stages else []) + [axis[k - 1]]
                surfaces.append(geo.addPlaneSurface([geo.addCurveLoop(edges)]))
            base, slope = [levels[0]], sides
        geo.synchronize()
        for k, surface in enumerate(surfaces, start=1):
            gmsh.model.addPhysicalGroup(2, [surface], k)
        gmsh.model.addPhysicalGroup(1, axis, PILE["axis"])
        gmsh.model.addPhysicalGroup(1, base, PILE["base"])
        gmsh.model.addPhysicalGroup(1, slope, PILE["slope"])
        gmsh.model.mesh.generate(2)
    return _finish(comm, 2)
