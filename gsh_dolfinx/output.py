"""Output a ParaView user can open, written so that a crash leaves earlier output readable.

- XDMF/HDF5, one file pair per physical field, interpolated into a named output space
  (P1 for velocity and T_g, DG0 for cellwise strain and stress quantities). Each write
  opens the file in append mode and closes it again, so every written step is complete
  on disk.
- CSV time series (probes, integrals), appended and flushed line by line on rank 0.
- summary.json and checkpoints are written to a temporary name and renamed into place.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Callable

import h5py
import numpy as np
import ufl
from dolfinx import fem, io
from mpi4py import MPI

from .compat import expression, function_space


def prepare_directory(path: str | Path, comm: MPI.Comm) -> Path:
    """Create the output directory (rank 0) and return it on every rank."""
    path = Path(path)
    if comm.rank == 0:
        path.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    return path


def write_json(path: str | Path, data: dict, comm: MPI.Comm) -> None:
    """Write JSON atomically from rank 0."""
    if comm.rank == 0:
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")
        os.replace(tmp, path)
    comm.barrier()


def _jsonable(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, complex):
        return [x.real, x.imag]
    raise TypeError(f"{type(x)} is not JSON serialisable")


class FieldWriter:
    """Writes named UFL expressions of the state to XDMF/HDF5, one file per field."""

    def __init__(self, mesh, directory: Path, fields: dict[str, tuple[ufl.core.expr.Expr, str]]):
        """fields: name -> (expression, space) with space 'P1' or 'DG0'."""
        self.mesh, self.dir = mesh, directory
        self.items = []
        for name, (expr, space) in fields.items():
            shape = expr.ufl_shape
            family, degree = ("Lagrange", 1) if space == "P1" else ("DG", 0)
            cell = mesh.ufl_cell()
            if shape == ():
                el = ufl.FiniteElement(family, cell, degree)
            elif len(shape) == 1:
                el = ufl.VectorElement(family, cell, degree, dim=shape[0])
            else:
                el = ufl.TensorElement(family, cell, degree, shape=shape)
            V = function_space(mesh, el)
            f = fem.Function(V, name=name)
            self.items.append((name, f, expression(expr, V)))
        self.started = False

    def paths(self) -> list[Path]:
        """The .xdmf files this writer produces."""
        return [self.dir / f"{name}.xdmf" for name, _, _ in self.items]

    def write(self, t: float) -> None:
        """Evaluate every field at the current state and append it at time t."""
        comm = self.mesh.comm
        for name, f, expr in self.items:
            f.interpolate(expr)
            f.x.scatter_forward()
            mode = "a" if self.started else "w"
            with io.XDMFFile(comm, str(self.dir / f"{name}.xdmf"), mode) as xdmf:
                if not self.started:
                    xdmf.write_mesh(self.mesh)
                xdmf.write_function(f, t)
        self.started = True


class TimeSeries:
    """A CSV time series written line by line from rank 0."""

    def __init__(self, path: Path, columns: list[str], comm: MPI.Comm):
        self.path, self.columns, self.comm = path, columns, comm
        if comm.rank == 0:
            with open(path, "w", newline="") as fh:
                csv.writer(fh).writerow(columns)

    def append(self, values: list[float]) -> None:
        """Add one row (the values must already be reduced over ranks)."""
        if self.comm.rank == 0:
            with open(self.path, "a", newline="") as fh:
                csv.writer(fh).writerow([f"{v:.17g}" for v in values])


def write_table(path: Path, columns: list[str], rows, comm: MPI.Comm) -> None:
    """Write a whole CSV table at once from rank 0 (series kept in memory during the run)."""
    if comm.rank == 0:
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(columns)
            out.writerows([f"{v:.17g}" for v in row] for row in rows)
        os.replace(tmp, path)


def integral(expr: ufl.core.expr.Expr, mesh) -> Callable[[], float]:
    """A compiled integral of expr over the mesh, summed over ranks when called."""
    from .compat import form
    compiled = form(expr * ufl.dx(domain=mesh))
    return lambda: mesh.comm.allreduce(fem.assemble_scalar(compiled), op=MPI.SUM)


# ----- checkpoints -----

def _gather(u: fem.Function) -> np.ndarray | None:
    im, bs = u.function_space.dofmap.index_map, u.function_space.dofmap.index_map_bs
    local = u.x.array[: im.size_local * bs].copy()
    parts = u.function_space.mesh.comm.gather(local, root=0)
    return np.concatenate(parts) if parts is not None else None


def write_checkpoint(path: Path, functions: dict[str, fem.Function], attrs: dict) -> None:
    """Write Functions and scalar attributes to HDF5 (rank 0, atomically); same rank count to read."""
    comm = next(iter(functions.values())).function_space.mesh.comm
    data = {name: _gather(u) for name, u in functions.items()}
    if comm.rank == 0:
        tmp = path.with_suffix(".tmp")
        with h5py.File(tmp, "w") as h5:
            for name, arr in data.items():
                h5.create_dataset(name, data=arr)
            for key, value in attrs.items():
                h5.attrs[key] = value
            h5.attrs["ranks"] = comm.size
        os.replace(tmp, path)
    comm.barrier()


def read_checkpoint(path: Path, functions: dict[str, fem.Function]) -> dict:
    """Read a checkpoint written by write_checkpoint into the given Functions; returns the attributes."""
    comm = next(iter(functions.values())).function_space.mesh.comm
    attrs, data = None, None
    if comm.rank == 0:
        try:
            with h5py.File(path, "r") as h5:
                attrs = dict(h5.attrs)
                data = {name: h5[name][...] for name in functions}
        except (OSError, KeyError) as err:
            attrs = {"error": f"checkpoint '{path}' cannot be read: {err}"}
    attrs = comm.bcast(attrs, root=0)
    if "error" in attrs:
        raise ValueError(attrs["error"])
    if int(attrs["ranks"]) != comm.size:
        raise ValueError(f"checkpoint '{path}' was written on {attrs['ranks']} ranks; "
                         f"restart it on the same number (this run has {comm.size})")
    for name, u in functions.items():
        im, bs = u.function_space.dofmap.index_map, u.function_space.dofmap.index_map_bs
        n = im.size_local * bs
        sizes = comm.gather(n, root=0)
        chunks, error = None, None
        if comm.rank == 0:
            if data[name].size != sum(sizes):
                error = (f"checkpoint '{path}' holds {data[name].size} values for '{name}', "
                         f"the model has {sum(sizes)}")
            else:
                chunks = np.split(data[name], np.cumsum(sizes)[:-1])
        error = comm.bcast(error, root=0)
        if error:
            raise ValueError(error)
        u.x.array[:n] = comm.scatter(chunks, root=0)
        u.x.scatter_forward()
    return {k: v for k, v in attrs.items() if k != "ranks"}
