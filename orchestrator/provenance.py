"""Provenance of a run: what ran, with which FMUs and project version, in which units.

Next to ``<name>.csv`` and ``<name>.mat`` the master writes (:func:`write_run_files`):

``<name>.scenario.toml``
    The resolved scenario: the scenario file (built-in or the user's) with every ``--set``
    applied, i.e. exactly what ran.  ``orchestrate run <name>.scenario.toml`` (with the same
    ``--fmu-dir``; FMUs named by model name are looked up there, FMUs given as paths are
    written as absolute paths) runs it again and gives the same results.
``<name>.units.csv``
    One row per CSV column, header ``column,unit,description`` (same order as the CSV
    header; ``time`` first).  An empty ``unit`` means the FMU declares none.  Read it with
    ``pandas.read_csv(path, keep_default_na=False)``, :mod:`csv`, or MATLAB's ``readtable``.
    The MAT file carries the same units as a struct ``units`` (one field per MAT variable).
``<name>.provenance.json``
    Project name, version (package metadata) and git commit (if the package runs from a
    git checkout), Python and library versions, the scenario's source and the settings that
    differ from it (``overrides``), each FMU's file name, path, SHA-256, GUID,
    ``model_sha256`` and ``bundle_sha256`` (``{module: sha256}`` of its bundled Python
    modules; the fingerprints the FMU declares, ``null`` for an FMU that declares none), the
    columns with their units, and the names of the other files.
    ``<name>.metrics.json`` refers to it (``run.provenance``).

:func:`find_run` reads a result folder back (``orchestrate plot RUN_DIR``).
"""
from __future__ import annotations

import copy
import csv
import datetime as _dt
import functools
import hashlib
import json
import logging
import math
import platform
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .files import SCENARIO_DIR
from .fmu_interface import FmuInterface
from .grid import on_grid
from .version import DISTRIBUTION, git_revision, project_version, version_text

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import Scenario

__all__ = ["DISTRIBUTION", "PROVENANCE_FORMAT", "RunFiles", "column_units", "find_run",
           "git_revision", "project_version", "read_units", "replot", "resolved_scenario", "toml_dumps",
           "version_text", "write_run_files"]

log = logging.getLogger(__name__)

#: Value of ``"format"`` in ``<name>.provenance.json``.
PROVENANCE_FORMAT = "maglev-shaft-fmi run provenance 1"


def _library_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str] = {"python": platform.python_version()}
    for name in ("fmpy", "numpy", "scipy", "numba", "pythonfmu"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


# ----------------------------------------------------------------------------- TOML writer
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_string(s: str) -> str:
    out = ['"']
    for ch in s:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        multiline = ("\n" in value and "'''" not in value and not value.endswith("'")
                     and not any((ord(c) < 0x20 and c not in "\n\t") or ord(c) == 0x7F
                                 for c in value))
        return f"'''\n{value}'''" if multiline else _toml_string(value)
    if isinstance(value, (_dt.datetime, _dt.date, _dt.time)):
        return value.isoformat()
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}"
                               for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, Mapping)
                                                                   for v in value)


def _toml_table(table: Mapping[str, Any], path: list[str], lines: list[str]) -> None:
    scalars = [(k, v) for k, v in table.items()
               if not isinstance(v, Mapping) and not _is_table_array(v)]
    for k, v in scalars:
        lines.append(f"{_toml_key(str(k))} = {_toml_value(v)}")
    for k, v in table.items():
        sub = [*path, _toml_key(str(k))]
        if isinstance(v, Mapping):
            # a table holding only tables needs no header of its own
            if not v or any(not isinstance(x, Mapping) and not _is_table_array(x)
                            for x in v.values()):
                lines.append("")
                lines.append(f"[{'.'.join(sub)}]")
            _toml_table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                lines.append("")
                lines.append(f"[[{'.'.join(sub)}]]")
                _toml_table(item, sub, lines)


def toml_dumps(data: Mapping[str, Any], header: Sequence[str] = ()) -> str:
    """Write a dict (as :func:`tomllib.loads` returns them) as TOML text.

    Parameters
    ----------
    data : mapping
        Tables, arrays, strings, numbers (``nan``/``inf`` included), booleans, dates.
    header : sequence of str
        Comment lines put first (without ``#``).

    Returns
    -------
    str
        Text that :func:`tomllib.loads` reads back to ``data`` (checked).

    Raises
    ------
    TypeError
        For a value TOML cannot hold.
    ValueError
        If the text would not read back to ``data`` (a bug of this writer).
    """
    lines = [f"# {h}" if h else "#" for h in header]
    top = [(k, v) for k, v in data.items() if not isinstance(v, Mapping) and not _is_table_array(v)]
    for k, v in top:
        lines.append(f"{_toml_key(str(k))} = {_toml_value(v)}")
    rest = {k: v for k, v in data.items() if isinstance(v, Mapping) or _is_table_array(v)}
    body: list[str] = []
    _toml_table(rest, [], body)
    text = "\n".join(lines + body).lstrip("\n") + "\n"
    if not _same(tomllib.loads(text), data):
        raise ValueError("TOML writer: the text does not read back to the data")
    return text


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


# ----------------------------------------------------------------------------- resolved scenario
def _is_fmu_name(ref: str) -> bool:
    """As :func:`orchestrator.scenario._fmu_file`: a model name, not a path."""
    return not (ref.endswith(".fmu") or "/" in ref or "\\" in ref)


def resolved_scenario(scenario: "Scenario") -> tuple[dict[str, Any], dict[str, Any]]:
    """The scenario as it ran, as a TOML-ready dict, and the settings that differ from its file.

    The scenario file (:attr:`Scenario.source`) is read again and given the validated values
    of the run: ``[scenario]`` name, description, stop and step time, and every instance's
    start values (these are all that ``--set`` can change).  FMUs given as paths become
    absolute paths; FMUs given by model name stay names.  A scenario built from a dict
    (no file) is written out from its validated fields (connections explicit).

    Returns
    -------
    resolved : dict
        Loads again with :func:`orchestrator.scenario.scenario_from_dict` to the same run.
    overrides : dict
        ``{"scenario.key" or "instance.parameter": value}`` of the values that differ
        from the file (the ``--set`` of the run); empty without a file.
    """
    source = scenario.source
    raw: dict[str, Any] | None = None
    if source is not None:
        try:
            with Path(source).open("rb") as f:
                raw = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            log.warning("scenario file %s not readable again (%s); writing the scenario from "
                        "its validated fields", source, exc)
    if raw is None:
        return _from_fields(scenario), {}
    data = copy.deepcopy(raw)
    overrides: dict[str, Any] = {}
    table = data.setdefault("scenario", {})
    for key, value in (("name", scenario.name), ("description", scenario.description),
                       ("stop_time", scenario.stop_time), ("step_size", scenario.step_size)):
        if key == "description" and not value and key not in table:
            continue
        if key not in table or not _same_value(table[key], value):
            overrides[f"scenario.{key}"] = value
        table[key] = value
    fmus = data.setdefault("fmus", {})
    for spec in scenario.instances:
        entry = fmus.setdefault(spec.name, {})
        ref = entry.get("fmu")
        if not isinstance(ref, str) or not _is_fmu_name(ref):
            entry["fmu"] = str(spec.fmu)
        old = entry.get("parameters", {})
        old = old if isinstance(old, Mapping) else {}
        for pname, value in spec.parameters.items():
            if pname not in old or not _same_value(old[pname], value):
                overrides[f"{spec.name}.{pname}"] = value
        if spec.parameters or "parameters" in entry:
            entry["parameters"] = dict(spec.parameters)
    return data, overrides


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) == float(b) or (math.isnan(float(a)) and math.isnan(float(b)))
    return _same(a, b)


def _from_fields(scenario: "Scenario") -> dict[str, Any]:
    fmus: dict[str, Any] = {}
    for spec in scenario.instances:
        entry: dict[str, Any] = {"fmu": str(spec.fmu)}
        if spec.parameters:
            entry["parameters"] = dict(spec.parameters)
        if getattr(spec, "unconnected", ()):
            entry["unconnected"] = list(spec.unconnected)
        if spec.mapping:
            entry["map"] = {
                name: {k: v for k, v in (("variable", m.variable), ("unit", m.unit),
                                         ("sign", m.sign), ("offset", m.offset)) if v is not None}
                for name, m in spec.mapping.items()}
        fmus[spec.name] = entry
    sc: dict[str, Any] = {"name": scenario.name}
    if scenario.description:
        sc["description"] = scenario.description
    sc.update(stop_time=scenario.stop_time, step_size=scenario.step_size)
    data: dict[str, Any] = {
        "scenario": sc, "fmus": fmus,
        "connections": {"auto": False,
                        "explicit": [[str(c.source), str(c.target)] for c in scenario.connections]},
    }
    if scenario.events:
        data["events"] = [{"time": ev.time, "variable": str(ev.variable), "value": ev.value}
                          for ev in scenario.events]
    data["record"] = {"variables": [str(r) for r in scenario.record]}
    if scenario.metrics:
        data["metrics"] = copy.deepcopy(dict(scenario.metrics))
    if scenario.plot:
        data["plot"] = copy.deepcopy(dict(scenario.plot))
    return data


# ----------------------------------------------------------------------------- units, FMUs
def column_units(scenario: "Scenario",
                 interfaces: Mapping[str, "FmuInterface"]) -> list[tuple[str, str, str]]:
    """``(column, unit, description)`` of every result column, ``time`` first.

    ``interfaces`` are the interfaces the master uses (mapped ones for mapped FMUs), so the
    units are those of the recorded values.  Unit ``""``: the FMU declares none.
    """
    rows = [("time", "s", "simulation time (communication point)")]
    for ref in scenario.record:
        var = interfaces[ref.instance].variables[ref.name]
        rows.append((str(ref), var.unit or "", var.description))
    return rows


@functools.lru_cache(maxsize=64)
def _file_sha256(path: Path, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fmu_entry(iface: "FmuInterface") -> dict[str, Any]:
    path = Path(iface.path)
    st = path.stat()
    # the fingerprints the FMU declares (FmuInterface.declared); the keys of the file keep
    # the names our FMUs give them
    var = iface.declared_variable("modelFingerprint")
    model_hash = var.start if var is not None and var.kind == "string" else None
    bundle = iface.declared_variable("bundleFingerprint")
    from maglev_fmi import parse_bundle_listing

    bundled = (parse_bundle_listing(bundle.start) if bundle is not None and bundle.kind == "string"
               and bundle.start else None)
    return {"file": path.name, "path": str(path), "file_sha256": _file_sha256(path, st.st_size,
                                                                                st.st_mtime_ns),
            "guid": iface.guid, "model_sha256": model_hash, "bundle_sha256": bundled,
            "model_name": iface.model_name,
            "fmi_version": iface.fmi_version, "generation_tool": iface.generation_tool}


# ----------------------------------------------------------------------------- writing
@dataclass(frozen=True)
class RunFiles:
    """The files of one run's result folder.

    Attributes
    ----------
    name : str
        Scenario name (the stem of every file).
    folder, csv, mat, units, scenario, provenance : Path
    """

    name: str
    folder: Path
    csv: Path
    mat: Path
    units: Path
    scenario: Path
    provenance: Path

    @classmethod
    def of(cls, folder: Path | str, name: str) -> "RunFiles":
        """The file names of scenario ``name`` in ``folder``."""
        folder = Path(folder)
        return cls(name, folder, folder / f"{name}.csv", folder / f"{name}.mat",
                   folder / f"{name}.units.csv", folder / f"{name}.scenario.toml",
                   folder / f"{name}.provenance.json")


def write_run_files(scenario: "Scenario", interfaces: Mapping[str, "FmuInterface"],
                    folder: Path | str) -> RunFiles:
    """Write ``<name>.scenario.toml``, ``<name>.units.csv`` and ``<name>.provenance.json``.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario about to run.
    interfaces : mapping
        ``{instance: FmuInterface}`` as the master uses them.
    folder : Path or str
        The run's result folder (created if missing).

    Returns
    -------
    RunFiles
    """
    files = RunFiles.of(folder, scenario.name)
    files.folder.mkdir(parents=True, exist_ok=True)
    resolved, overrides = resolved_scenario(scenario)
    where = scenario.source if scenario.source is not None else "a scenario given as a dict"
    header = [f"Resolved scenario {scenario.name}: {where}",
              "with every --set applied, as it ran (written by orchestrate "
              f"{project_version()}; see {files.provenance.name}).",
              f"Run it again: orchestrate run {files.scenario.name}"
              " (FMUs named by model name are looked up in --fmu-dir)."]
    if overrides:
        header.append("Changed from the file: " + ", ".join(f"{k} = {v!r}"
                                                            for k, v in overrides.items()))
    files.scenario.write_text(toml_dumps(resolved, header), encoding="utf-8")

    units = column_units(scenario, interfaces)
    with files.units.open("w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(("column", "unit", "description"))
        writer.writerows(units)


    source = Path(scenario.source).resolve() if scenario.source is not None else None
    builtin = (source.stem if source is not None and source.parent == SCENARIO_DIR.resolve()
               else None)
    provenance = {
        "format": PROVENANCE_FORMAT,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "project": {"name": DISTRIBUTION, "version": project_version(), "git": git_revision()},
        "environment": {**_library_versions(), "platform": platform.platform()},
        "scenario": {"name": scenario.name, "description": scenario.description,
                     "source": None if source is None else str(source), "builtin": builtin,
                     "overrides": overrides, "stop_time_s": scenario.final_time,
                     "step_size_s": scenario.step_size, "n_steps": scenario.n_steps},
        "fmus": {spec.name: _fmu_entry(interfaces[spec.name]) for spec in scenario.instances},
        "files": {"csv": files.csv.name, "mat": files.mat.name, "units": files.units.name,
                  "scenario": files.scenario.name},
        "columns": [{"column": c, "unit": u, "description": d} for c, u, d in units],
    }
    files.provenance.write_text(json.dumps(provenance, indent=2, allow_nan=True) + "\n",
                                encoding="utf-8")
    log.debug("provenance of %s written to %s", scenario.name, files.provenance)
    return files


# ----------------------------------------------------------------------------- reading
def read_units(path: Path | str) -> dict[str, str]:
    """``{column: unit}`` from a ``<name>.units.csv``."""
    with Path(path).open(encoding="utf-8", newline="") as f:
        return {row["column"]: row["unit"] for row in csv.DictReader(f)}


def find_run(folder: Path | str) -> tuple[RunFiles, dict[str, Any], dict[str, Any]]:
    """The files, provenance and resolved scenario of a run's result folder.

    Raises
    ------
    ValueError
        With a one-line message if ``folder`` is not a run's result folder (no single
        ``<name>.provenance.json`` with its CSV and scenario file).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder (give a run's result folder, e.g. "
                         "results/fig2)")
    found = sorted(folder.glob("*.provenance.json"))
    preferred = folder / f"{folder.name}.provenance.json"
    if preferred in found:
        found = [preferred]
    if len(found) != 1:
        what = "no" if not found else f"{len(found)}"
        raise ValueError(f"{folder} is not a run's result folder: {what} <name>.provenance.json "
                         "(written by `orchestrate run` next to the CSV)")
    try:
        provenance = json.loads(found[0].read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{found[0]}: unreadable provenance ({' '.join(str(exc).split())})") from None
    if not isinstance(provenance, dict) or provenance.get("format") != PROVENANCE_FORMAT:
        raise ValueError(f"{found[0]} is not a provenance file of this project")
    files = RunFiles.of(folder, str(provenance["scenario"]["name"]))
    for path in (files.csv, files.scenario):
        if not path.is_file():
            raise ValueError(f"{folder} is not a complete run's result folder: {path.name} missing")
    try:
        resolved = tomllib.loads(files.scenario.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{files.scenario}: unreadable ({' '.join(str(exc).split())})") from None
    return files, provenance, resolved


def replot(folder: Path | str) -> Path:
    """Redraw ``<folder>/<name>.png`` from a run's saved CSV and resolved scenario.

    Same layout as after the run (:func:`orchestrator.paper.analysis.analyse_run`): the scenario's
    ``[plot] kind`` (default ``timeseries``) and ``columns``, its event times, the units
    of the saved columns.  Nothing is simulated and no FMU is needed.

    Raises
    ------
    ValueError
        If ``folder`` is not a run's result folder, or the plot kind is unknown.
    """
    from .plots import held_columns, plot_run
    from .recorder import read_csv

    files, provenance, resolved = find_run(folder)
    data = read_csv(files.csv)
    if files.units.is_file():
        units = read_units(files.units)
    else:
        units = {c["column"]: c["unit"] for c in provenance.get("columns", [])}
    plot = resolved.get("plot", {}) if isinstance(resolved.get("plot"), dict) else {}
    h = float(resolved.get("scenario", {}).get("step_size", provenance["scenario"]["step_size_s"]))
    events = []
    for ev in resolved.get("events", []) or []:
        t = ev.get("time") if isinstance(ev, dict) else None
        if isinstance(t, (int, float)) and not isinstance(t, bool):
            n = on_grid(float(t), h)
            events.append(float(t) if n is None else n * h)
    units = {c: u for c, u in units.items() if u}
    models = {inst: str(entry.get("model_name", "")) for inst, entry in (provenance.get("fmus") or {}).items()
              if isinstance(entry, dict)}
    description = provenance.get("scenario", {}).get("description") or files.name
    return plot_run(str(plot.get("kind", "timeseries")), data, files.folder / f"{files.name}.png",
                    title=description, events=sorted(events), units=units,
                    columns=plot.get("columns"), held=held_columns(list(data), models))
