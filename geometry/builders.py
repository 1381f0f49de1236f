"""gmsh domain builders. The model is built on rank 0 only and distributed by dolfinx."""

from __future__ import annotations

import gmsh
from mpi4py import MPI

from dolfinx.io import gmshio

# Facet markers shared by all builders.
BOUNDARY = {"left": 1, "right": 2, "bottom": 3, "top": 4}


_gmsh_started = False


def _start() -> None:
    global _gmsh_started
    if not _gmsh_started:                      # gmsh 4.8 has no isInitialized()
        gmsh.initialize()
        _gmsh_started = True
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("gsh")


def _finish(comm: MPI.Comm, gdim: int):
    mesh, cell_tags, facet_tags = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=gdim)
    gmsh.model.remove()
    return mesh, cell_tags, facet_tags


def interval(comm: MPI.Comm, length: float, cells: int):
    """Line [0, length] with `cells` equal elements; ends marked left/right."""
    if not length > 0:
        raise ValueError(f"length = {length} is out of range (allowed: length > 0)")
    if cells < 1:
        raise ValueError(f"cells = {cells} is out of range (allowed: cells >= 1)")
    _start()
    if comm.rank == 0:
        p0 = gmsh.model.geo.addPoint(0.0, 0.0, 0.0)
        p1 = gmsh.model.geo.addPoint(length, 0.0, 0.0)
        line = gmsh.model.geo.addLine(p0, p1)
        gmsh.model.geo.mesh.setTransfiniteCurve(line, cells + 1)
        gmsh.model.geo.synchronize()
        gmsh.model.addPhysicalGroup(1, [line], 1)
        gmsh.model.addPhysicalGroup(0, [p0], BOUNDARY["left"])
        gmsh.model.addPhysicalGroup(0, [p1], BOUNDARY["right"])
        gmsh.model.mesh.generate(1)
    return _finish(comm, 1)


def rectangle(comm: MPI.Comm, width: float, height: float, size: float):
    """Rectangle [0, width] x [0, height] of triangles of about `size`; sides marked."""
    for name, value in (("width", width), ("height", height), ("size", size)):
        if not value > 0:
            raise ValueError(f"{name} = {value} is out of range (allowed: {name} > 0)")
    _start()
    if comm.rank == 0:
        rect = gmsh.model.occ.addRectangle(0.0, 0.0, 0.0, width, height)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [rect], 1)
        for dim, tag in gmsh.model.getBoundary([(2, rect)], oriented=False):
            x, y, _ = gmsh.model.occ.getCenterOfMass(dim, tag)
            if abs(x) < 1e-12 * width:
                name = "left"
            elif abs(x - width) < 1e-12 * width:
                name = "right"
            elif abs(y) < 1e-12 * height:
                name = "bottom"
            else:
                name = "top"
            gmsh.model.addPhysicalGroup(1, [tag], BOUNDARY[name])
        gmsh.option.setNumber("Mesh.CharacteristicLengthMax", size)
        gmsh.model.mesh.generate(2)
    return _finish(comm, 2)
