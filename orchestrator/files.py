"""Finding and reading the orchestrator's TOML files: built-in names or paths, parsed once.

Scenarios and sweeps are named alike: a built-in name is the stem of a ``.toml`` file in the
package's ``scenarios/`` or ``sweeps/`` folder; anything ending in ``.toml`` or containing a
path separator is a path.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .schema import close_matches, one_line

__all__ = ["SCENARIO_DIR", "SWEEP_DIR", "builtin_files", "find_file", "read_toml"]

#: Folder of the built-in scenario files.
SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
#: Folder of the built-in sweep files.
SWEEP_DIR = Path(__file__).resolve().parent / "sweeps"


def builtin_files(folder: Path) -> dict[str, Path]:
    """The ``.toml`` files of ``folder`` as ``{name (file stem): path}``, sorted by name."""
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def find_file(path_or_name: str | Path, folder: Path, kind: str,
              error_type: type[ScenarioError] = ScenarioError) -> Path:
    """Resolve a built-in name (a file stem in ``folder``) or a path to a ``kind`` file.

    Raises
    ------
    ScenarioError (``error_type``)
        For an unknown built-in name (with close matches and the list of built-ins) or a
        missing file.
    """
    text = str(path_or_name)
    if isinstance(path_or_name, Path) or text.endswith(".toml") or "/" in text or "\\" in text:
        path = Path(path_or_name)
        if not path.is_file():
            raise error_type(f"{kind} file {path} not found")
        return path
    builtins = builtin_files(folder)
    if text not in builtins:
        raise error_type(f"unknown built-in {kind} '{text}'{close_matches(text, builtins)}; "
                         f"built-in {kind}s: {', '.join(builtins) or '(none)'}; "
                         f"give a path ending in .toml for a {kind} file")
    return builtins[text]


def read_toml(path: Path, kind: str, error_type: type[ScenarioError] = ScenarioError) -> dict[str, Any]:
    """Parse a ``kind`` file (``scenario``, ``sweep``); raises ``error_type`` with one line."""
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise error_type(f"{path.name}: invalid TOML: {one_line(str(exc))}") from None
    except OSError as exc:
        raise error_type(f"cannot read {kind} file {path}: {exc}") from None
