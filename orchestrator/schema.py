"""Reading the tables of the orchestrator's TOML files: keys, value types and close matches.

Every file the orchestrator reads (scenarios, sweeps, the ``[metrics]``, ``[plot]`` and
``[fmus.<name>.map]`` tables) is checked with these helpers, so that every mistake is reported
alike: one line naming the file, the table and the key, with close matches for a misspelt
name (``unknown key 'sett' in the file (top level); close matches: set``).
"""
from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from .errors import ScenarioError

__all__ = ["IDENTIFIER", "FILE_NAME", "one_line", "close_matches", "type_name", "check_keys",
           "TableReader"]

#: A Python identifier: instance names, sweep variables, summary columns, mapped names.
IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: A name that also names result files: letters, digits and ``_ . + -``.
FILE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]*$")


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) replaced by one space."""
    return " ".join(text.split())


def close_matches(word: str, candidates: Iterable[str], n: int = 3) -> str:
    """``"; close matches: a, b"`` for the candidates similar to ``word`` (or ``""``)."""
    matches = difflib.get_close_matches(word, list(candidates), n=n, cutoff=0.6)
    return f"; close matches: {', '.join(matches)}" if matches else ""


def type_name(value: object) -> str:
    """The TOML name of a value's type (``boolean``, ``integer``, ``float``, ``string``,
    ``array``, ``table``), for messages."""
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: str,
               error: Callable[[str], Exception] = ScenarioError) -> None:
    """Raise ``error("unknown key 'k' in <where>; close matches: ...")`` for the first key of
    ``table`` not in ``allowed`` (without a close match the message lists the allowed keys)."""
    for key in table:
        if key not in allowed:
            hint = close_matches(key, allowed) or f"; allowed keys: {', '.join(allowed)}"
            raise error(f"unknown key '{key}' in {where}{hint}")


class TableReader:
    """Typed access to the tables of one file; every error is prefixed with the file's label.

    Parameters
    ----------
    label : str
        Names the file in messages (its name, or ``scenario`` / ``sweep`` for a dict).
    error_type : type
        The exception raised: :class:`~orchestrator.errors.ScenarioError` or a subclass.
    """

    def __init__(self, label: str, error_type: type[ScenarioError] = ScenarioError) -> None:
        self.label = label
        self.error_type = error_type

    def error(self, message: str) -> ScenarioError:
        """The exception for ``message`` (to be raised by the caller)."""
        return self.error_type(f"{self.label}: {message}")

    def check_keys(self, table: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
        """:func:`check_keys` with this file's label and error type."""
        check_keys(table, allowed, where, self.error)

    def table(self, parent: Mapping[str, Any], key: str, where: str, *,
              required: bool = False) -> dict[str, Any]:
        """The sub-table ``parent[key]`` (empty if absent and not ``required``)."""
        if key not in parent:
            if required:
                raise self.error(f"missing table {where}")
            return {}
        value = parent[key]
        if not isinstance(value, dict):
            raise self.error(f"{where} must be a table, not {type_name(value)}")
        return value

    def number(self, table: Mapping[str, Any], key: str, where: str, *,
               required: bool = True, default: float | None = None) -> float:
        """``table[key]`` as a finite float (integers accepted, booleans not)."""
        if key not in table:
            if required:
                raise self.error(f"missing required key '{key}' in {where}")
            assert default is not None
            return default
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"{where} {key} must be a number, not {type_name(value)} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(f"{where} {key} = {value!r} must be finite")
        return value

    def integer(self, table: Mapping[str, Any], key: str, where: str) -> int:
        """``table[key]`` as an integer (booleans not)."""
        value = table.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{where} {key} must be an integer, not {type_name(value)} {value!r}")
        return value

    def string(self, table: Mapping[str, Any], key: str, where: str, *,
               required: bool = True, default: str = "") -> str:
        """``table[key]`` as a string."""
        if key not in table:
            if required:
                raise self.error(f"missing required key '{key}' in {where}")
            return default
        value = table[key]
        if not isinstance(value, str):
            raise self.error(f"{where} {key} must be a string, not {type_name(value)} {value!r}")
        return value
