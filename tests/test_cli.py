"""The gsh command's listings: every scene, every option, the parameter TOML round trip."""

import dataclasses

from gsh_dolfinx import Parameters
from gsh_dolfinx.cli import main, split_petsc_options
from gsh_dolfinx.scenes import SCENES


def test_scenes_lists_every_scene(capsys):
    assert main(["scenes"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == list(SCENES)


def test_options_lists_every_option_with_its_default(capsys):
    for name, scene in SCENES.items():
        assert main(["options", name]) == 0
        lines = capsys.readouterr().out.splitlines()
        fields = dataclasses.fields(scene.Options)
        assert [line.split()[0] for line in lines] == [f.name for f in fields]
        for line, f in zip(lines, fields):
            assert line.split("=", 1)[1].strip().startswith(repr(f.default))


def test_unknown_scene_is_exit_2(capsys):
    assert main(["options", "nope"]) == 2
    assert "unknown scene 'nope'" in capsys.readouterr().err


def test_params_prints_the_defaults_as_toml(tmp_path, capsys):
    assert main(["params"]) == 0
    path = tmp_path / "p.toml"
    path.write_text(capsys.readouterr().out)
    assert Parameters.from_toml(path) == Parameters()


def test_petsc_options_keep_their_values_in_order():
    petsc, plain = split_petsc_options(["run", "x", "-gsh_ksp_type", "gmres", "-gsh_snes_monitor",
                                        "-gsh_pc_type", "hypre", "--out", "d"])
    assert petsc == {"gsh_ksp_type": "gmres", "gsh_snes_monitor": "", "gsh_pc_type": "hypre"}
    assert plain == ["run", "x", "--out", "d"]
