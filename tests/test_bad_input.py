"""Bad input through the real command line: one line naming the setting and its allowed range,
exit code 2, no traceback, and nothing written or overwritten.

Each class of bad input is one `gsh run` subprocess; all are started at once (they only
import and validate) and their results shared by the tests below.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


ROOT = Path(__file__).resolve().parents[1]

# name -> (arguments after `gsh run`, words the one-line message must hold)
CASES = {
    "unknown scene": (["nosuch"], ["'nosuch'", "known:", "telegraph"]),
    "unknown parameter": (["stability", "--set", "foo=1"], ["'foo'", "scene options:"]),
    "wrong type": (["telegraph", "--set", "cells=abc"], ["'cells'", "must be int", "2 <= cells <= 100000"]),
    "wrong choice": (["stability", "--set", "integrator=rk4"], ["'integrator'", "be, cn, bdf2"]),
    "NaN": (["telegraph", "--set", "pressure=nan"], ["'pressure'", "nan", "0 < pressure <= 1e+08"]),
    "negative": (["stability", "--set", "B0=-1"], ["'B0'", "-1", "0 < B0"]),
    "out of range": (["stability", "--set", "alpha_bar=1.5"], ["'alpha_bar'", "0 <= alpha_bar < 1"]),
    "inconsistent parameters": (["stability", "--set", "rho_lp=1700"],
                                ["'rho_lp'", "rho_cp = 1600", "rho_bar < rho_lp < rho_cp"]),
    "missing mesh file": (["stability", "--set", "mesh=MISSING/none.msh"], ["'mesh'", "no such file"]),
    "corrupt mesh file": (["stability", "--set", "mesh=CORRUPT"], ["'mesh'", "cannot be read as a mesh"]),
    "mesh file without physical groups": (["stability", "--set", "mesh=NOGROUPS"],
                                          ["'mesh'", "no cells in a physical group"]),
    "impossible time span": (["stability", "--set", "t_end=1", "--set", "dt=2"],
                             ["'dt'", "t_end", "0 < dt <= t_end"]),
    "negative end time": (["stability", "--set", "t_end=-1"], ["'t_end'", "0 < t_end"]),
    "too many steps": (["stability", "--set", "t_end=1e9", "--set", "dt=1e-9"], ["'dt'", "t_end/dt <="]),
    "missing parameter file": (["stability", "--params", "MISSING/p.toml"], ["p.toml'", "does not exist"]),
    "density above close packing": (["stability", "--set", "density=1700"],
                                    ["'density'", "rho_cp = 1600", "rho_bar"]),
}


def _mesh_files(tmp: Path) -> dict[str, str]:
    corrupt = tmp / "corrupt.msh"
    corrupt.write_text("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\nnot a number\n")
    # a valid gmsh 2.2 file of one line element with no physical group
    nogroups = tmp / "nogroups.msh"
    nogroups.write_text("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n2\n1 0 0 0\n2 1 0 0\n$EndNodes\n"
                        "$Elements\n1\n1 1 2 0 0 1 2\n$EndElements\n")
    return {"CORRUPT": str(corrupt), "NOGROUPS": str(nogroups), "MISSING": str(tmp / "missing")}


def _substitute(arg: str, subs: dict[str, str]) -> str:
    for key, path in subs.items():
        arg = arg.replace(key, path)
    return arg


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Run every case at once: name -> (returncode, stderr, stdout, out_dir, existing_dir, before)."""
    tmp = tmp_path_factory.mktemp("bad_input")
    subs = _mesh_files(tmp)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = {}
    for i, (name, (args, _)) in enumerate(CASES.items()):
        args = [_substitute(a, subs) for a in args]
        new_dir = tmp / f"new_{i}"                    # must not be created
        existing = tmp / f"existing_{i}"              # must not be touched
        existing.mkdir()
        (existing / "summary.json").write_text('{"status": "finished"}\n')
        before = (existing / "summary.json").stat().st_mtime_ns
        out = new_dir if i % 2 == 0 else existing
        procs[name] = (subprocess.Popen([sys.executable, "-m", "gsh_dolfinx", "run", *args, "--out", str(out)],
                                        cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True), new_dir, existing, before)
    out = {}
    for name, (proc, new_dir, existing, before) in procs.items():
        stdout, stderr = proc.communicate(timeout=600)
        out[name] = (proc.returncode, stderr, stdout, new_dir, existing, before)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_gives_one_line_exit_2_and_writes_nothing(results, name):
    code, stderr, stdout, new_dir, existing, before = results[name]
    lines = stderr.strip().splitlines()
    assert code == 2, (code, stderr)
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith("gsh: error: ")
    for word in CASES[name][1]:
        assert word in lines[0], (word, lines[0])
    assert not new_dir.exists()
    assert sorted(p.name for p in existing.iterdir()) == ["summary.json"]
    assert (existing / "summary.json").stat().st_mtime_ns == before
    assert stdout == ""
