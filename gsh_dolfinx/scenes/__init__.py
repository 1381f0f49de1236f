"""The shipped scenes, found by module: each has SUMMARY, FIELDS, TERMS, an Options dataclass and run()."""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

from ..validation import ParameterError

SCENES: dict[str, ModuleType] = {
    info.name: importlib.import_module(f"{__name__}.{info.name}")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name)
    if not info.name.startswith("_")
}


def get(name: str) -> ModuleType:
    """The scene module of that name; ParameterError naming the known scenes otherwise."""
    try:
        return SCENES[name]
    except KeyError:
        raise ParameterError(f"unknown scene '{name}' (known: {', '.join(SCENES)})") from None


def fields_and_terms_table() -> str:
    """Markdown table of the fields each scene solves and the terms it keeps."""
    rows = ["| scene | fields solved | terms | summary |", "|---|---|---|---|"]
    for name, scene in SCENES.items():
        rows.append(f"| `{name}` | {', '.join(scene.FIELDS.names())} | "
                    f"{', '.join(sorted(scene.TERMS)) or '-'} | {scene.SUMMARY} |")
    return "\n".join(rows) + "\n"
