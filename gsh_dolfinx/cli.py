"""The `gsh` command: list scenes, print parameters, run a scene (also under mpirun)."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from mpi4py import MPI
from petsc4py import PETSc

from .compat import quiet_jit
from .params import Parameters, markdown_table
from .runner import configure, rank0_print, run_scene
from .scenes import SCENES, fields_and_terms_table
from .scenes import get as get_scene
from .timeint import Interrupted, StepFailure, TimeStepper
from .validation import ParameterError, allowed


def _settings(pairs: list[str]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name:
            raise ParameterError(f"--set '{pair}' must have the form name=value")
        out[name.strip()] = value.strip()
    return out


def parser() -> argparse.ArgumentParser:
    """The argument parser of `gsh`."""
    ap = argparse.ArgumentParser(prog="gsh", description="Granular Solid Hydrodynamics in FEniCSx. "
                                 "PETSc options for the nonlinear solver pass through with the "
                                 "prefix -gsh_ (e.g. -gsh_snes_monitor).")
    sub = ap.add_subparsers(dest="command", required=True)
    sc = sub.add_parser("scenes", help="list the shipped scenes")
    sc.add_argument("--markdown", action="store_true", help="print the fields-and-terms table")
    o = sub.add_parser("options", help="list a scene's options: default, allowed range, meaning")
    o.add_argument("scene")
    p = sub.add_parser("params", help="print the default material parameters as TOML")
    p.add_argument("--markdown", action="store_true", help="print the README table instead")
    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a scene option or material parameter (repeatable)")
    r.add_argument("--params", metavar="FILE", help="material parameters from a TOML file")
    r.add_argument("--out", metavar="DIR", help="output directory (default results/SCENE)")
    r.add_argument("--quiet", action="store_true", help="no progress lines and scene notes, only errors")
    r.add_argument("--checkpoint-every", type=int, default=0, metavar="N",
                   help="write OUT/checkpoint.h5 every N time steps (always on SIGINT/SIGTERM)")
    return ap


def options_table(scene_name: str) -> str:
    """One line per option of a scene: name = default, allowed range, meaning."""
    scene = get_scene(scene_name)
    lines = []
    for f in dataclasses.fields(scene.Options):
        rule = "text" if isinstance(f.default, str) and not f.metadata.get("choices") else allowed(f.name, f.metadata)
        lines.append(f"{f.name:<18} = {repr(f.default):<28} # {rule}; {f.metadata['doc']}")
    return "\n".join(lines) + "\n"


def split_petsc_options(argv: list[str]) -> tuple[dict[str, str], list[str]]:
    """Separate -gsh_* PETSc options (each with its value, if one follows) from gsh's own arguments."""
    petsc, plain, i = {}, [], 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("-gsh_"):
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            takes_value = nxt is not None and not nxt.startswith("-")
            petsc[a[1:]] = nxt if takes_value else ""
            i += 2 if takes_value else 1
        else:
            plain.append(a)
            i += 1
    return petsc, plain


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input, 1 for a failed run)."""
    argv = sys.argv[1:] if argv is None else argv
    petsc, plain = split_petsc_options(argv)
    args = parser().parse_args(plain)
    try:
        if args.command == "scenes" and args.markdown:
            print(fields_and_terms_table(), end="")
            return 0
        if args.command == "scenes":
            for name, scene in SCENES.items():
                print(f"{name:14s} {scene.SUMMARY}")
            return 0
        if args.command == "options":
            print(options_table(args.scene), end="")
            return 0
        if args.command == "params":
            print(markdown_table() if args.markdown else Parameters().to_toml(), end="")
            return 0
        settings = _settings(args.set)
        opts = PETSc.Options()
        for name, value in petsc.items():
            opts[name] = value
        configure(args.scene, settings, args.params)       # all input checked before anything runs
    except (ParameterError, ValueError) as err:
        _error(f"gsh: error: {err}")
        return 2
    quiet_jit()
    log = rank0_print
    if args.quiet:
        TimeStepper.show_progress = False
        log = _silent
    try:
        run_scene(args.scene, settings, args.out, args.params, log=log, checkpoint_every=args.checkpoint_every)
    except ParameterError as err:            # input only a running scene can check (e.g. its steps)
        _error(f"gsh: error: {err}")
        return 2
    except StepFailure as err:
        _error(f"gsh: run stopped: {err}")
        return 1
    except Interrupted as err:
        _error(f"gsh: {err}")
        return 130
    return 0


def _silent(*args, **kwargs) -> None:
    """The log of a --quiet run."""


def _error(message: str) -> None:
    if MPI.COMM_WORLD.rank == 0:
        print(message, file=sys.stderr, flush=True)
