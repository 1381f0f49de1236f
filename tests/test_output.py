"""What FieldWriter writes is what was computed: XDMF/HDF5 read back with h5py hold the
P1 values at the vertices and the DG0 values at the cell midpoints of a known field,
and a process that dies after some writes leaves those steps readable.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
import ufl
from dolfinx import mesh as dmesh
from mpi4py import MPI

from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.output import FieldWriter, TimeSeries, prepare_directory, write_checkpoint, read_checkpoint

quiet_jit()
REPO = Path(__file__).resolve().parents[1]


def field(x) -> np.ndarray:
    """The scalar field written, as a closed form (affine in x, so P1 and DG0 represent it exactly)."""
    return 1.0 + 2.0 * x[0] - 3.0 * x[1]


def _shared_tmp(tmp_path: Path, comm: MPI.Comm) -> Path:
    return prepare_directory(Path(comm.bcast(str(tmp_path), root=0)), comm)


def step_time(key: str) -> float:
    """dolfinx names a step's dataset by its time with '.' written as '_' ('0_5' for 0.5)."""
    return float(key.replace("_", "."))


def _gather_owned(f) -> np.ndarray:
    im, bs = f.function_space.dofmap.index_map, f.function_space.dofmap.index_map_bs
    parts = f.function_space.mesh.comm.allgather(f.x.array[: im.size_local * bs])
    return np.concatenate(parts)


@pytest.mark.mpi
def test_written_values_read_back(tmp_path):
    """P1 scalar and vector, DG0 scalar: file values = closed form at vertices / midpoints = Function values."""
    comm = MPI.COMM_WORLD
    out = _shared_tmp(tmp_path, comm)
    mesh = dmesh.create_unit_square(comm, 4, 3)
    x = ufl.SpatialCoordinate(mesh)
    f_ufl = 1.0 + 2.0 * x[0] - 3.0 * x[1]
    writer = FieldWriter(mesh, out, {"f": (f_ufl, "P1"), "g": (f_ufl, "DG0"),
                                     "v": (ufl.as_vector([f_ufl, 2 * f_ufl, 0]), "P1")})
    for t in (0.0, 0.5):
        writer.write(t)
    funcs = {name: f for name, f, _ in writer.items}
    owned = {name: _gather_owned(f) for name, f in funcs.items()}
    if comm.rank == 0:
        for name in ("f", "g", "v"):
            with h5py.File(out / f"{name}.h5", "r") as h5:
                X = h5["Mesh/mesh/geometry"][...]
                cells = h5["Mesh/mesh/topology"][...]
                steps = sorted(h5[f"Function/{name}"].keys(), key=step_time)
                assert [step_time(s) for s in steps] == [0.0, 0.5]
                values = h5[f"Function/{name}/{steps[-1]}"][...]
            if name == "f":       # vertex values: the P1 interpolant at the vertices is exact
                np.testing.assert_allclose(values[:, 0], field(X.T), rtol=0, atol=1e-14)
                assert values.shape[0] == X.shape[0] == owned["f"].size
            elif name == "g":     # cell values at midpoints (affine field: the mean over the cell)
                mid = X[cells].mean(axis=1)
                np.testing.assert_allclose(values[:, 0], field(mid.T), rtol=0, atol=1e-14)
                assert values.shape[0] == cells.shape[0] == owned["g"].size
            else:                 # vectors padded to 3 components
                np.testing.assert_allclose(values[:, :2], np.column_stack([field(X.T), 2 * field(X.T)]),
                                           atol=1e-14)
                np.testing.assert_array_equal(values[:, 2], 0.0)
            # and the file holds the Function's own values (as multisets: the orderings differ)
            mine = owned[name] if name != "v" else owned["v"].reshape(-1, 3)[:, 0]
            np.testing.assert_allclose(np.sort(values[:, 0]), np.sort(mine), atol=1e-14)
    comm.barrier()


@pytest.mark.mpi
def test_checkpoint_round_trip(tmp_path):
    """write_checkpoint/read_checkpoint return the same owned values and attributes on any rank count."""
    from dolfinx import fem
    comm = MPI.COMM_WORLD
    out = _shared_tmp(tmp_path, comm)
    mesh = dmesh.create_unit_interval(comm, 10)
    V = fem.FunctionSpace(mesh, ("DG", 1))
    u = fem.Function(V)
    u.interpolate(lambda x: np.sin(3 * x[0]))
    write_checkpoint(out / "c.h5", {"u": u}, {"t": 0.25, "step": 7})
    v = fem.Function(V)
    attrs = read_checkpoint(out / "c.h5", {"u": v})
    assert attrs["t"] == 0.25 and attrs["step"] == 7
    np.testing.assert_array_equal(v.x.array, u.x.array)     # ghosts updated as well


def test_csv_time_series(tmp_path):
    """TimeSeries writes a header and full-precision rows."""
    ts = TimeSeries(tmp_path / "s.csv", ["t", "a"], MPI.COMM_SELF)
    ts.append([0.1, 1.0 / 3.0])
    lines = (tmp_path / "s.csv").read_text().splitlines()
    assert lines[0] == "t,a" and float(lines[1].split(",")[1]) == 1.0 / 3.0


CRASH = textwrap.dedent("""
    import os, sys
    import numpy as np, ufl
    from mpi4py import MPI
    from dolfinx import mesh as dmesh, fem
    from pathlib import Path
    from gsh_dolfinx.output import FieldWriter
    mesh = dmesh.create_unit_interval(MPI.COMM_SELF, 6)
    amp = fem.Constant(mesh, 0.0)
    x = ufl.SpatialCoordinate(mesh)
    writer = FieldWriter(mesh, Path(sys.argv[1]), {"a": (amp * x[0], "P1"), "b": (amp * x[0], "DG0")})
    for k in range(3):
        amp.value = k + 1.0
        writer.write(0.1 * k)
    os._exit(3)          # dies without closing or flushing anything further
""")


def test_crash_leaves_earlier_steps_readable(tmp_path):
    """os._exit after three writes: both files hold all three steps, the XDMF lists them."""
    r = subprocess.run([sys.executable, "-c", CRASH, str(tmp_path)], cwd=REPO,
                       env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, capture_output=True)
    assert r.returncode == 3, r.stderr.decode()
    for name, centre in (("a", False), ("b", True)):
        with h5py.File(tmp_path / f"{name}.h5", "r") as h5:
            X = h5["Mesh/mesh/geometry"][...][:, 0]
            if centre:
                X = X[h5["Mesh/mesh/topology"][...]].mean(axis=1)
            steps = sorted(h5[f"Function/{name}"].keys(), key=step_time)
            assert len(steps) == 3
            for k, s in enumerate(steps):
                np.testing.assert_allclose(h5[f"Function/{name}/{s}"][...][:, 0], (k + 1.0) * X, atol=1e-14)
        grid = ET.parse(tmp_path / f"{name}.xdmf").getroot().find(".//Grid[@GridType='Collection']")
        assert len(grid.findall("Grid")) == 3


def test_checkpoint_of_other_rank_count_is_refused(tmp_path):
    """A checkpoint records its rank count; reading it on another count is a one-line error."""
    from dolfinx import fem
    mesh = dmesh.create_unit_interval(MPI.COMM_SELF, 4)
    u = fem.Function(fem.FunctionSpace(mesh, ("DG", 0)))
    write_checkpoint(tmp_path / "c.h5", {"u": u}, {"t": 0.0})
    with h5py.File(tmp_path / "c.h5", "a") as h5:
        h5.attrs["ranks"] = 2                 # as if written by a two-rank run
    with pytest.raises(ValueError, match="written on 2 ranks"):
        read_checkpoint(tmp_path / "c.h5", {"u": u})
    with pytest.raises(ValueError, match="cannot be read"):
        read_checkpoint(tmp_path / "missing.h5", {"u": u})
