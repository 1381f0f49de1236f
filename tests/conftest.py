"""Under MPI (more than one rank) run only tests marked ``mpi``.

``make test`` already selects ``-m "mpi and not slow"`` for its MPI pass; this
keeps a bare ``mpirun -n 2 python -m pytest`` from running serial-only tests.
"""
import pytest


def _mpi_size():
    try:
        from mpi4py import MPI
    except ImportError:
        return 1
    return MPI.COMM_WORLD.size


def pytest_collection_modifyitems(config, items):
    if _mpi_size() <= 1:
        return
    skip = pytest.mark.skip(reason="not marked mpi; skipped when run on several MPI ranks")
    for item in items:
        if item.get_closest_marker("mpi") is None:
            item.add_marker(skip)
