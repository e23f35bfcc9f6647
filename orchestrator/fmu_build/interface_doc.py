"""``docs/interface.md``: every variable of every FMU, generated from the FMUs' declarations.

Each FMU's interface is declared once (:class:`maglev_fmi.FmuDeclaration`, read through the
slave class's ``interface_declaration()``); this module renders it as Markdown tables, so the
reference cannot drift from the FMUs (``tests/test_docs.py`` compares the file with
:func:`render`).  Regenerate it after changing a port or a parameter::

    python -m orchestrator.fmu_build.interface_doc > docs/interface.md
"""
from __future__ import annotations

import math
import sys
from typing import Any

from .build import FMU_SPECS, slave_class

__all__ = ["render", "main"]


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _number(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "inf" if math.isinf(value) else repr(value)
    return str(value)


def _range(p: Any) -> str:
    if p.enumeration is not None:
        return ", ".join(f"{k} = {name}" for k, (name, _) in enumerate(p.enumeration[1]))
    if p.minimum is None and p.maximum is None:
        return ""
    low = "" if p.minimum is None else _number(p.minimum)
    high = "" if p.maximum is None else _number(p.maximum)
    return f"{low} ... {high}"


def _default(p: Any) -> str:
    if p.kind == "String":
        text = str(p.default)
        return f"`{text}`" if len(text) <= 30 else f"({len(text)} characters)"
    return _number(p.default)


def render() -> str:
    """The Markdown text of ``docs/interface.md``."""
    lines = [
        "# FMU interface reference",
        "",
        "Generated from the FMUs' declarations (`maglev_plant.interface`, `maglev_control.interface`;",
        "`python -m orchestrator.fmu_build.interface_doc > docs/interface.md`): do not edit by hand.",
        "Every Real carries its unit in `modelDescription.xml`; value references follow the order of",
        "the tables (parameters, then inputs and outputs), then the String constants `model_sha256` and",
        "`bundle_sha256` (docs/design.md section 10). The FMI 3.0 variants have the same variables",
        "(and the independent variable `time`). docs/design.md section 8 explains the interface.",
        "",
    ]
    for spec in FMU_SPECS:
        cls = slave_class(spec)
        decl = cls.interface_declaration()
        lines += [f"## {decl.model_name}", "", _cell(cls.description), ""]
        if decl.sampling_period is not None:
            lines += [f"Sampling period: the parameter `{decl.sampling_period}`; the communication step must "
                      "divide it (docs/design.md section 7).", ""]
        lines += ["| causality | name | unit | group | description |", "|---|---|---|---|---|"]
        for port in decl.ports:
            extra = " (NaN allowed)" if port.nonfinite_ok else ""
            lines.append(f"| {port.causality} | `{port.name}` | {port.unit} | {port.group} | "
                         f"{_cell(port.description)}{extra} |")
        lines += ["", f"Parameters of {decl.model_name}:", "",
                  "| name | type | unit | default | range | variability | description |",
                  "|---|---|---|---|---|---|---|"]
        for p in decl.parameters:
            lines.append(f"| `{p.name}` | {p.kind} | {p.unit or ''} | {_cell(_default(p))} | {_cell(_range(p))} | "
                         f"{p.variability} | {_cell(p.description)} |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    """Write :func:`render` to standard output."""
    sys.stdout.write(render())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
