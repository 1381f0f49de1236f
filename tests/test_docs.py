"""The README's generated tables match the code (regenerate with `gsh params/scenes --markdown`)."""

import re
from pathlib import Path

from gsh_dolfinx.params import markdown_table
from gsh_dolfinx.scenes import fields_and_terms_table

README = (Path(__file__).parents[1] / "README.md").read_text()


def _block(key: str) -> str:
    m = re.search(rf"<!-- BEGIN {key}[^\n]*-->\n(.*?)<!-- END {key} -->", README, flags=re.S)
    assert m, f"README has no {key} block"
    return m.group(1)


def test_parameter_table_is_current():
    assert _block("parameters") == markdown_table()


def test_scene_table_is_current():
    assert _block("scenes") == fields_and_terms_table()
