"""Scenario files: TOML in, typed frozen dataclasses out, validated against the FMUs.

A scenario names FMU instances, their start parameters, the connections between them,
timed events, what to record and (free-form) metrics::

    [scenario]
    name = "fig2"                 # required; also the name of the result files
    description = "..."           # optional
    stop_time = 0.1               # [s] required, > 0, a multiple of step_size
    step_size = 0.001             # [s] communication step, required, > 0

    [fmus.plant]                  # instance name -> FMU
    fmu = "ShaftPlantCurrent"     # model name (<fmu_dir>/<name>.fmu) or path to a .fmu
    [fmus.plant.parameters]       # start values of parameters and inputs
    Y_0 = -1e-4
    [fmus.plant.map]              # optional: present a foreign FMU under our names and units
    Y_mv = { variable = "y_A_um", unit = "m", sign = -1, offset = 0.0 }   # orchestrator.mapping
    # inputs deliberately left at their start values (see "No open loop" below)
    # unconnected = ["F_dist_x", "F_dist_y", "F_dist_z"]    # also glob patterns: ["F_dist_*"], ["*"]

    [connections]
    auto = true                   # connect every input to the unique same-named output
    explicit = [["plant.X", "controller.X"]]   # [from output, to input]; override auto

    [[events]]                    # set a tunable parameter or an input at a grid time
    time = 0.04
    variable = "controller.discretization"
    value = 1

    [record]
    variables = ["plant.Y", "controller.*"]    # default: every output of every instance

    [metrics]                     # orchestrator.metrics (schema), orchestrator.status (expect)
    [plot]                        # kind = "fig2" | "fig3" | "fig4" | "timeseries", columns = [...]

:func:`load_scenario` parses, applies ``--set`` overrides and validates everything against
the FMUs' ``modelDescription.xml`` (read with :func:`fmpy.read_model_description`) before
anything is instantiated; ``[metrics]`` and ``[plot]`` are checked against their schemas and
the recorded columns (:func:`orchestrator.metrics.validate_metrics_spec`,
:func:`orchestrator.plots.validate_plot_spec`), so that no mistake surfaces after the run.
Every problem raises one :class:`~orchestrator.errors.ScenarioError` with a one-line message
naming the offending item (and close matches for misspellings); a value given by ``--set`` is
named as the ``--set`` argument.

No open loop: every input of every instance must be connected, given a start value
(``[fmus.<name>.parameters]``), set by an event, or declared in ``[fmus.<name>] unconnected``
(names or glob patterns of inputs left at their start values).  Any other input is an error
naming it, with a close match where another instance has an output of a similar name (a
missing connection or ``map`` entry, the usual cause).  Declared names must be inputs of the
instance and not connected; each pattern must match at least one input.
"""
from __future__ import annotations

import copy
import difflib
import fnmatch
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable

from .errors import ScenarioError
from .files import SCENARIO_DIR, builtin_files, find_file, read_toml
from .fmu_interface import FmuInterface, Value, VariableInfo, coerce_value, read_interface
from .grid import GRID_RTOL, MAX_STEPS, on_grid
from .mapping import UnitDef, VariableMap, check_mapped_causality, mapped_interface, parse_mapping, unit_table
from .schema import FILE_NAME, IDENTIFIER, TableReader, close_matches, type_name

__all__ = [
    "Value", "VariableInfo", "FmuInterface", "VariableRef", "InstanceSpec", "Connection",
    "Event", "Scenario", "BUILTIN_DIR", "builtin_scenarios", "scenario_path", "load_scenario",
    "scenario_from_dict", "missing_fmus", "read_interface", "check_compatibility", "coerce_value",
    "on_grid", "GRID_RTOL", "MAX_STEPS",
]

#: Folder of the built-in scenario files.
BUILTIN_DIR = SCENARIO_DIR

_RESERVED_INSTANCES = frozenset({"scenario", "time"})
#: inputs that may stay open without being declared ``unconnected``: the excitation inputs of
#: the controller FMUs (the injection point of ``orchestrate margins``, docs/design.md section
#: 11), whose default 0 switches the excitation off
OPTIONAL_INPUTS = ("exc_*",)
#: Top-level tables of a scenario file.
_TABLES = ("scenario", "fmus", "connections", "events", "record", "metrics", "plot")


# ----------------------------------------------------------------------------- scenario types
@dataclass(frozen=True, order=True)
class VariableRef:
    """``instance.name`` (the name is everything after the first dot)."""

    instance: str
    name: str

    def __str__(self) -> str:
        return f"{self.instance}.{self.name}"

    @classmethod
    def parse(cls, text: str) -> "VariableRef":
        """Split ``"instance.name"`` at the first dot.

        Raises
        ------
        ScenarioError
            If there is no dot or a part is empty.
        """
        inst, dot, name = text.partition(".")
        if not dot or not inst or not name:
            raise ScenarioError(f"'{text}' is not of the form instance.variable")
        return cls(inst, name)


@dataclass(frozen=True)
class InstanceSpec:
    """One FMU instance of a scenario.

    Attributes
    ----------
    name : str
        Instance name (``[fmus.<name>]``), a Python identifier.
    fmu : Path
        Resolved path of the ``.fmu`` file.
    parameters : Mapping[str, Value]
        Start values (parameters and inputs), coerced to the variables' types.
    mapping : Mapping[str, VariableMap]
        ``[fmus.<name>.map]``: scenario name -> the FMU's variable, unit, sign, offset
        (:mod:`orchestrator.mapping`); empty for an FMU used under its own names.
    unconnected : tuple[str, ...]
        ``[fmus.<name>] unconnected`` as written: names or glob patterns of inputs that are
        deliberately left at their start values.
    """

    name: str
    fmu: Path
    parameters: Mapping[str, Value] = field(default_factory=lambda: MappingProxyType({}))
    mapping: Mapping[str, "VariableMap"] = field(default_factory=lambda: MappingProxyType({}))
    unconnected: tuple[str, ...] = ()


@dataclass(frozen=True)
class Connection:
    """Data flow from an output to an input, updated at every communication point."""

    source: VariableRef
    target: VariableRef

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class Event:
    """Set ``variable`` to ``value`` at communication point ``step`` (time ``step * h``).

    Applied after the connections are updated and before the FMUs step from that point.
    """

    time: float
    step: int
    variable: VariableRef
    value: Value


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (build it with :func:`load_scenario` or :func:`scenario_from_dict`).

    Attributes
    ----------
    name, description : str
    stop_time : float
        Requested stop time [s]; the run ends at ``n_steps * step_size``.
    step_size : float
        Communication step ``h`` [s].
    n_steps : int
        ``K = stop_time / step_size`` (an integer by validation).
    instances : tuple[InstanceSpec, ...]
        In file order (also the order in which the master steps them).
    auto_connect : bool
        ``[connections] auto``.
    explicit_connections : tuple[Connection, ...]
        As written in the file.
    connections : tuple[Connection, ...]
        All connections the master makes: by name (if ``auto_connect``) plus explicit ones,
        explicit ones replacing automatic ones to the same input.
    events : tuple[Event, ...]
        Sorted by step (stable: file order within a step).
    record : tuple[VariableRef, ...]
        Recorded columns, in order (besides ``time``).
    metrics : Mapping[str, Any]
        The ``[metrics]`` table as written, validated (for :mod:`orchestrator.metrics`).
    plot : Mapping[str, Any]
        The ``[plot]`` table as written, validated (for :mod:`orchestrator.plots`).
    source : Path or None
        The scenario file.
    """

    name: str
    description: str
    stop_time: float
    step_size: float
    n_steps: int
    instances: tuple[InstanceSpec, ...]
    auto_connect: bool
    explicit_connections: tuple[Connection, ...]
    connections: tuple[Connection, ...]
    events: tuple[Event, ...]
    record: tuple[VariableRef, ...]
    metrics: Mapping[str, Any]
    plot: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    source: Path | None = None

    def instance(self, name: str) -> InstanceSpec:
        """The instance called ``name`` (``KeyError`` if there is none)."""
        for inst in self.instances:
            if inst.name == name:
                return inst
        raise KeyError(name)

    @property
    def final_time(self) -> float:
        """``n_steps * step_size``, the time the run ends at."""
        return self.n_steps * self.step_size

    @property
    def columns(self) -> list[str]:
        """Result column names: ``time`` then ``instance.variable`` per recorded variable."""
        return ["time"] + [str(r) for r in self.record]


# ----------------------------------------------------------------------------- file lookup
def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario files ``{name (file stem): path}``, sorted by name."""
    return builtin_files(SCENARIO_DIR)


def scenario_path(path_or_name: str | Path) -> Path:
    """Resolve a built-in name (no ``.toml`` suffix) or a path to a scenario file.

    Raises
    ------
    ScenarioError
        For an unknown built-in or a missing file.
    """
    return find_file(path_or_name, SCENARIO_DIR, "scenario")


def _fmu_file(ref: str, base_dir: Path, fmu_dir: Path) -> tuple[Path, bool]:
    """``(path, is_model_name)`` of an ``fmu = ...`` entry."""
    if ref.endswith(".fmu") or "/" in ref or "\\" in ref:
        p = Path(ref).expanduser()
        return (p if p.is_absolute() else base_dir / p), False
    return fmu_dir / f"{ref}.fmu", True


def _default_fmu_dir() -> Path:
    from .fmu_build.build import default_build_dir

    return default_build_dir()


# ----------------------------------------------------------------------------- overrides
#: Keys of the ``[scenario]`` table.
_SCENARIO_KEYS = ("name", "description", "stop_time", "step_size")


def _apply_overrides(raw: dict[str, Any], overrides: Mapping[str, str | float] | None,
                     ctx: TableReader) -> tuple[dict[tuple[str, str], str], dict[tuple[str, str], str]]:
    """Apply ``--set`` overrides in place.

    Returns
    -------
    texts : dict
        ``{(instance, name): text}``: the raw texts of string-valued overrides.
    labels : dict
        ``{(instance or "scenario", name): "--set key=value"}``: how errors name each
        override (as the argument the user typed, not as a key of the file).
    """
    texts: dict[tuple[str, str], str] = {}
    labels: dict[tuple[str, str], str] = {}
    if not overrides:
        return texts, labels
    given = raw.get("fmus")
    fmus: dict[str, Any] = given if isinstance(given, dict) else {}
    for key, value in overrides.items():
        target, dot, name = str(key).partition(".")
        if not dot or not target or not name:
            raise ctx.error(f"--set {key}: expected instance.name=VALUE or scenario.key=VALUE")
        label = f"--set {key}={value}"
        parsed: Value
        if isinstance(value, str):
            try:
                parsed = float(value)
            except ValueError:
                parsed = value
        else:
            parsed = value
        if target == "scenario":
            if name not in _SCENARIO_KEYS:
                raise ctx.error(f"{label}: [scenario] has no key '{name}'"
                                f"{close_matches(name, _SCENARIO_KEYS)}; keys: {', '.join(_SCENARIO_KEYS)}")
            labels[(target, name)] = label
            table = raw.setdefault("scenario", {})
            if not isinstance(table, dict):
                raise ctx.error("[scenario] must be a table")
            # name and description stay text
            table[name] = value if name in ("name", "description") and isinstance(value, str) else parsed
            continue
        if target == "metrics":
            _set_metrics(raw, ctx, name, value, label)
            continue
        if target not in fmus:
            raise ctx.error(f"{label}: unknown instance '{target}'{close_matches(target, fmus)}; "
                            f"instances: {', '.join(fmus) or '(none)'}")
        inst = fmus[target]
        if not isinstance(inst, dict):
            continue  # reported by the validation
        params = inst.setdefault("parameters", {})
        if isinstance(params, dict):
            params[name] = parsed
            labels[(target, name)] = label
            if isinstance(value, str):
                texts[(target, name)] = value
    return texts, labels


def _set_metrics(raw: dict[str, Any], ctx: TableReader, name: str, value: str | float, label: str) -> None:
    """``--set metrics.<key>=VALUE`` for the keys a sweep may vary too
    (:data:`orchestrator.metrics.METRICS_SETTABLE`); the value is read as a TOML value
    (``0.002``, ``[["steady", 0.05, 0.1]]``), checked with the rest of ``[metrics]``."""
    import tomllib

    from .metrics import METRICS_SETTABLE

    if name not in METRICS_SETTABLE:
        raise ctx.error(f"{label}: metrics.{name} cannot be set{close_matches(name, METRICS_SETTABLE)}; "
                        f"settable: {', '.join('metrics.' + k for k in METRICS_SETTABLE)}")
    parsed: object = value
    if isinstance(value, str):
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            raise ctx.error(f"{label}: {value!r} is not a number or a TOML array") from None
    table = raw.setdefault("metrics", {})
    if not isinstance(table, dict):
        raise ctx.error("[metrics] must be a table")
    table[name] = parsed


# ----------------------------------------------------------------------------- loading
def missing_fmus(path_or_name: str | Path, fmu_dir: Path | str | None = None) -> list[str]:
    """Model names of the FMUs a scenario refers to by name that are missing in ``fmu_dir``.

    Only a light parse of the file (no validation); FMUs given as paths are not reported.
    Meant for the CLI, which builds missing FMUs before loading the scenario.
    """
    path = scenario_path(path_or_name)
    raw = read_toml(path, "scenario")
    fdir = Path(fmu_dir) if fmu_dir is not None else _default_fmu_dir()
    fmus = raw.get("fmus")
    out: list[str] = []
    if isinstance(fmus, dict):
        for inst in fmus.values():
            ref = inst.get("fmu") if isinstance(inst, dict) else None
            if isinstance(ref, str):
                p, is_name = _fmu_file(ref, path.parent, fdir)
                if is_name and not p.is_file() and ref not in out:
                    out.append(ref)
    return out


def load_scenario(path_or_name: str | Path, fmu_dir: Path | str | None = None,
                  overrides: Mapping[str, str | float] | None = None) -> Scenario:
    """Read, override and validate a scenario.

    Parameters
    ----------
    path_or_name : str or Path
        A built-in scenario name (a file stem in :data:`BUILTIN_DIR`, no ``.toml``), or the
        path of a ``.toml`` file.
    fmu_dir : Path or str, optional
        Where ``fmu = "<model name>"`` entries are looked up as ``<fmu_dir>/<name>.fmu``
        (default: :func:`orchestrator.fmu_build.build.default_build_dir`).
    overrides : mapping, optional
        ``{"instance.name": value}`` start-value overrides and ``{"scenario.key": value}``
        (e.g. ``scenario.stop_time``), as given by ``--set``; string values are parsed as
        floats when possible.  Applied before validation.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For any problem, with a one-line message naming the offending item.
    """
    path = scenario_path(path_or_name)
    raw = read_toml(path, "scenario")
    return scenario_from_dict(raw, base_dir=path.parent, fmu_dir=fmu_dir, overrides=overrides,
                              label=path.name, source=path)


def scenario_from_dict(raw: Mapping[str, Any], *, base_dir: Path | str = ".",
                       fmu_dir: Path | str | None = None,
                       overrides: Mapping[str, str | float] | None = None,
                       label: str = "scenario", source: Path | None = None) -> Scenario:
    """Validate a scenario given as the dict a TOML file parses to.

    Parameters
    ----------
    raw : mapping
        Same structure as the TOML file (see the module docstring).  Not modified.
    base_dir : Path or str
        Relative ``.fmu`` paths are relative to this folder.
    fmu_dir, overrides
        As for :func:`load_scenario`.
    label : str
        Prefix of error messages (the file name when loading a file).
    source : Path, optional
        Stored in :attr:`Scenario.source`.

    Raises
    ------
    ScenarioError
    """
    ctx = TableReader(label)
    if not isinstance(raw, Mapping):
        raise ctx.error("a scenario must be a table")
    data: dict[str, Any] = copy.deepcopy(dict(raw))
    override_texts, set_labels = _apply_overrides(data, overrides, ctx)
    fdir = Path(fmu_dir) if fmu_dir is not None else _default_fmu_dir()
    ctx.check_keys(data, _TABLES, "the file (top level)")

    head = _parse_scenario(ctx, data, set_labels)
    instances, interfaces = _parse_fmus(ctx, data, Path(base_dir), fdir, head.step_size,
                                        override_texts, set_labels)

    def lookup(text: object, where: str) -> tuple[VariableRef, VariableInfo]:
        return _lookup(ctx, interfaces, text, where)

    auto, explicit, connections = _parse_connections(ctx, data, instances, interfaces, lookup)
    events = _parse_events(ctx, data, head, lookup, {c.target for c in connections})
    _check_closed_loop(ctx, instances, interfaces, connections, events)
    record = _parse_record(ctx, data, instances, interfaces, lookup)
    metrics, plot = _parse_metrics_and_plot(ctx, data, record, head.stop_time)

    scenario = Scenario(
        name=head.name, description=head.description, stop_time=head.stop_time,
        step_size=head.step_size, n_steps=head.n_steps, instances=tuple(instances),
        auto_connect=auto,
        explicit_connections=tuple(explicit), connections=tuple(connections),
        events=tuple(events), record=tuple(record), metrics=MappingProxyType(metrics),
        plot=MappingProxyType(plot), source=source)
    try:
        check_compatibility(scenario, interfaces)
    except ScenarioError as exc:
        raise ctx.error(str(exc)) from None
    return scenario


@dataclass(frozen=True)
class _Head:
    """The ``[scenario]`` table, validated."""

    name: str
    description: str
    stop_time: float
    step_size: float
    n_steps: int


#: ``lookup(text, where)``: the reference and variable named by an ``"instance.variable"`` text.
_Lookup = Callable[[object, str], "tuple[VariableRef, VariableInfo]"]


def _parse_scenario(ctx: TableReader, data: Mapping[str, Any],
                    set_labels: Mapping[tuple[str, str], str]) -> _Head:
    """``[scenario]``: name, description, stop time and communication step (on one grid)."""
    sc = ctx.table(data, "scenario", "[scenario]", required=True)
    ctx.check_keys(sc, _SCENARIO_KEYS, "[scenario]")

    def sc_where(key: str) -> str:
        """How messages name ``[scenario] key``: as the ``--set`` argument if it came from one."""
        label = set_labels.get(("scenario", key))
        return f"{label}: [scenario]" if label else "[scenario]"

    name = ctx.string(sc, "name", sc_where("name"))
    if not FILE_NAME.match(name):
        raise ctx.error(f"[scenario] name '{name}' must consist of letters, digits and _ . + - "
                        "(it names the result files)")
    description = ctx.string(sc, "description", "[scenario]", required=False)
    stop_time = ctx.number(sc, "stop_time", sc_where("stop_time"))
    step_size = ctx.number(sc, "step_size", sc_where("step_size"))
    if step_size <= 0.0:
        raise ctx.error(f"{sc_where('step_size')} step_size = {step_size!r} must be > 0")
    if stop_time <= 0.0:
        raise ctx.error(f"{sc_where('stop_time')} stop_time = {stop_time!r} must be > 0")
    n_steps = on_grid(stop_time, step_size)
    if n_steps is None or n_steps < 1:
        raise ctx.error(f"{sc_where('stop_time')} stop_time = {stop_time!r} s is not a multiple of "
                        f"step_size = {step_size!r} s (ratio {stop_time / step_size!r})")
    if n_steps > MAX_STEPS:
        raise ctx.error(f"{sc_where('stop_time')} stop_time / step_size = {n_steps} communication steps; more than "
                        f"{MAX_STEPS} is surely a unit mistake (step_size is in seconds)")
    return _Head(name, description, stop_time, step_size, n_steps)


def _parse_fmus(ctx: TableReader, data: Mapping[str, Any], base: Path, fdir: Path, step_size: float,
                override_texts: Mapping[tuple[str, str], str],
                set_labels: Mapping[tuple[str, str], str]
                ) -> tuple[list[InstanceSpec], dict[str, FmuInterface]]:
    """``[fmus.*]``: the instances, their FMUs (read and mapped), start values and
    ``unconnected`` lists; returns the instances and their (mapped) interfaces."""
    fmus = ctx.table(data, "fmus", "[fmus]", required=True)
    if not fmus:
        raise ctx.error("[fmus] declares no FMU instance")
    interfaces: dict[str, FmuInterface] = {}
    instances: list[InstanceSpec] = []
    for inst_name, inst in fmus.items():
        where = f"[fmus.{inst_name}]"
        if not IDENTIFIER.match(inst_name) or inst_name in _RESERVED_INSTANCES:
            raise ctx.error(f"instance name '{inst_name}' must be a Python identifier other "
                            f"than {', '.join(sorted(_RESERVED_INSTANCES))}")
        if not isinstance(inst, dict):
            raise ctx.error(f"{where} must be a table, not {type_name(inst)}")
        ctx.check_keys(inst, ("fmu", "parameters", "map", "unconnected"), where)
        ref = ctx.string(inst, "fmu", where)
        fmu_path, is_name = _fmu_file(ref, base, fdir)
        if not fmu_path.is_file():
            if is_name:
                given = fdir.resolve() != _default_fmu_dir().resolve()
                advice = (f"build them there with `orchestrate build --out {fdir}`, or give the "
                          "--fmu-dir that holds them" if given else
                          "run `orchestrate build` (or pass --fmu-dir)")
                raise ctx.error(f"FMU '{ref}' of instance {inst_name} not found: no file "
                                f"{fmu_path}; {advice}")
            raise ctx.error(f"FMU file {fmu_path} of instance {inst_name} not found")
        map_raw = ctx.table(inst, "map", f"[fmus.{inst_name}.map]")
        try:
            iface = read_interface(fmu_path)
            mapping = parse_mapping(map_raw, iface, inst_name, unit_table([fmu_path]))
        except ScenarioError as exc:
            raise ctx.error(str(exc)) from None
        iface = interfaces[inst_name] = mapped_interface(iface, mapping)
        params = _parse_parameters(ctx, inst, inst_name, iface, step_size, override_texts, set_labels)
        unconnected = _unconnected_list(ctx, inst.get("unconnected", []), iface, where)
        instances.append(InstanceSpec(inst_name, fmu_path.resolve(), MappingProxyType(params),
                                      MappingProxyType(mapping), unconnected))
    try:
        check_mapped_causality({i.name: i.mapping for i in instances if i.mapping}, interfaces)
    except ScenarioError as exc:
        raise ctx.error(str(exc)) from None
    return instances, interfaces


def _parse_parameters(ctx: TableReader, inst: Mapping[str, Any], inst_name: str, iface: FmuInterface,
                      step_size: float, override_texts: Mapping[tuple[str, str], str],
                      set_labels: Mapping[tuple[str, str], str]) -> dict[str, Value]:
    """``[fmus.<name>.parameters]``: start values of parameters and inputs, coerced to their
    variables' types; a sampling period ``Ta`` must be a multiple of the step."""
    params_raw = ctx.table(inst, "parameters", f"[fmus.{inst_name}.parameters]")
    params: dict[str, Value] = {}
    for pname, pvalue in params_raw.items():
        pwhere = set_labels.get((inst_name, pname)) or f"[fmus.{inst_name}.parameters] {pname}"
        var = iface.variables.get(pname)
        if var is None:
            settable = [v.name for v in iface.variables.values()
                        if v.causality in ("parameter", "input", "structuralParameter")]
            raise ctx.error(f"{pwhere}: {iface.model_name} has no variable '{pname}'"
                            f"{close_matches(pname, settable)}")
        if var.causality not in ("parameter", "input", "structuralParameter") \
                or var.variability == "constant":
            raise ctx.error(f"{pwhere}: {inst_name}.{pname} is {_describe(var)}; only "
                            "parameters and inputs can be given start values")
        if isinstance(pvalue, float) and var.kind in ("string", "int") and (inst_name, pname) in override_texts:
            # the text as typed: a string stays text, an integer is read exactly (not via a float)
            pvalue = override_texts[(inst_name, pname)]
        try:
            params[pname] = coerce_value(var, pvalue, pwhere)
        except ScenarioError as exc:
            raise ctx.error(str(exc)) from None
        problem = (_sampling_period_problem(inst_name, var, params[pname], step_size)
                   if iface.declared.get("samplingPeriod") == pname else None)
        if problem:
            raise ctx.error(f"{pwhere}: {problem}")
    return params


def _lookup(ctx: TableReader, interfaces: Mapping[str, FmuInterface], text: object,
            where: str) -> tuple[VariableRef, VariableInfo]:
    """The reference and variable of an ``"instance.variable"`` text (close matches if unknown)."""
    if not isinstance(text, str):
        raise ctx.error(f"{where}: expected 'instance.variable', not {type_name(text)} {text!r}")
    try:
        ref = VariableRef.parse(text)
    except ScenarioError as exc:
        raise ctx.error(f"{where}: {exc}") from None
    iface = interfaces.get(ref.instance)
    if iface is None:
        raise ctx.error(f"{where}: unknown instance '{ref.instance}' in '{text}'"
                        f"{close_matches(ref.instance, interfaces)}; instances: {', '.join(interfaces)}")
    var = iface.variables.get(ref.name)
    if var is None:
        raise ctx.error(f"{where}: instance {ref.instance} ({iface.model_name}) has no "
                        f"variable '{ref.name}'{close_matches(ref.name, iface.variables)}")
    return ref, var


def _parse_connections(ctx: TableReader, data: Mapping[str, Any], instances: Sequence[InstanceSpec],
                       interfaces: Mapping[str, FmuInterface], lookup: _Lookup
                       ) -> tuple[bool, list[Connection], list[Connection]]:
    """``[connections]``: ``auto``, the explicit connections as written, and every connection (by name
    if ``auto``, explicit ones replacing automatic ones to the same input)."""
    conn = ctx.table(data, "connections", "[connections]")
    ctx.check_keys(conn, ("auto", "explicit"), "[connections]")
    auto = conn.get("auto", True)
    if not isinstance(auto, bool):
        raise ctx.error(f"[connections] auto must be true or false, not {type_name(auto)} {auto!r}")
    explicit_raw = conn.get("explicit", [])
    if not isinstance(explicit_raw, list):
        raise ctx.error("[connections] explicit must be an array of [\"from\", \"to\"] pairs")
    explicit: list[Connection] = []
    fed: dict[VariableRef, Connection] = {}
    for i, pair in enumerate(explicit_raw):
        where = f"[connections] explicit[{i}]"
        if not (isinstance(pair, list) and len(pair) == 2):
            raise ctx.error(f"{where}: expected [\"instance.output\", \"instance.input\"], "
                            f"not {pair!r}")
        src, svar = lookup(pair[0], where)
        dst, dvar = lookup(pair[1], where)
        if svar.causality != "output":
            raise ctx.error(f"{where}: cannot connect from {src}: it is {_describe(svar)}, "
                            "not an output")
        if dvar.causality != "input":
            raise ctx.error(f"{where}: cannot connect to {dst}: it is {_describe(dvar)}, "
                            "not an input")
        _check_kinds(ctx, where, src, svar, dst, dvar)
        if dst in fed:
            raise ctx.error(f"{where}: input {dst} is already fed by {fed[dst].source}")
        c = Connection(src, dst)
        fed[dst] = c
        explicit.append(c)
    connections: list[Connection] = []
    if auto:
        for inst in instances:
            for var in interfaces[inst.name].inputs:
                dst = VariableRef(inst.name, var.name)
                if dst in fed:
                    continue
                sources = [VariableRef(other.name, var.name) for other in instances
                           if other.name != inst.name
                           and (o := interfaces[other.name].variables.get(var.name)) is not None
                           and o.causality == "output"]
                if len(sources) > 1:
                    raise ctx.error(f"[connections] input {dst} has several same-named sources "
                                    f"({', '.join(map(str, sources))}); add an explicit "
                                    "connection for it or set auto = false")
                if sources:
                    src = sources[0]
                    _check_kinds(ctx, "[connections] auto", src,
                                 interfaces[src.instance].variables[src.name], dst, var)
                    connections.append(Connection(src, dst))
    connections.extend(explicit)
    return auto, explicit, connections


def _parse_events(ctx: TableReader, data: Mapping[str, Any], head: _Head, lookup: _Lookup,
                  connected: set[VariableRef]) -> list[Event]:
    """``[[events]]``: tunable parameters and unconnected inputs set at grid times, sorted by
    step (file order within a step)."""
    events_raw = data.get("events", [])
    if not isinstance(events_raw, list):
        raise ctx.error("events must be an array of tables ([[events]])")
    stop_time, step_size = head.stop_time, head.step_size
    events: list[Event] = []
    for i, ev in enumerate(events_raw):
        where = f"[[events]] #{i + 1}"
        if not isinstance(ev, dict):
            raise ctx.error(f"{where} must be a table")
        ctx.check_keys(ev, ("time", "variable", "value"), where)
        t = ctx.number(ev, "time", where)
        if "variable" not in ev:
            raise ctx.error(f"missing required key 'variable' in {where}")
        if "value" not in ev:
            raise ctx.error(f"missing required key 'value' in {where}")
        ref, var = lookup(ev["variable"], where)
        where = f"[[events]] #{i + 1} ({ref} at t = {t!r} s)"
        if t < 0.0 or t > stop_time * (1.0 + GRID_RTOL):
            raise ctx.error(f"{where}: time must lie in [0, stop_time = {stop_time!r}] s")
        step = on_grid(t, step_size)
        if step is None:
            raise ctx.error(f"{where}: time is not on the communication grid "
                            f"k * {step_size!r} s (t/h = {t / step_size!r})")
        settable = (var.causality == "input"
                    or (var.causality == "parameter" and var.variability == "tunable"))
        if not settable:
            raise ctx.error(f"{where}: {ref} is {_describe(var)}; events can set only inputs "
                            "and parameters with variability tunable")
        if ref in connected:
            raise ctx.error(f"{where}: input {ref} is fed by a connection, which would overwrite "
                            "the event at the next step")
        try:
            value = coerce_value(var, ev["value"], where)
        except ScenarioError as exc:
            raise ctx.error(str(exc)) from None
        events.append(Event(time=step * step_size, step=step, variable=ref, value=value))
    events.sort(key=lambda e: e.step)
    return events


def _parse_record(ctx: TableReader, data: Mapping[str, Any], instances: Sequence[InstanceSpec],
                  interfaces: Mapping[str, FmuInterface], lookup: _Lookup) -> list[VariableRef]:
    """``[record]``: the recorded variables in order, duplicates removed (default: every
    numeric output of every instance; ``instance.*``: every numeric output of one)."""
    rec = ctx.table(data, "record", "[record]")
    ctx.check_keys(rec, ("variables",), "[record]")
    record: list[VariableRef] = []
    if "variables" in rec:
        names = rec["variables"]
        if not isinstance(names, list):
            raise ctx.error("[record] variables must be an array of 'instance.variable' strings")
        for i, text in enumerate(names):
            where = f"[record] variables[{i}]"
            if isinstance(text, str) and text.endswith(".*"):
                inst_name = text[:-2]
                if inst_name not in interfaces:
                    raise ctx.error(f"{where}: unknown instance '{inst_name}'"
                                    f"{close_matches(inst_name, interfaces)}")
                record.extend(VariableRef(inst_name, v.name)
                              for v in interfaces[inst_name].outputs if v.numeric)
                continue
            ref, var = lookup(text, where)
            if not var.numeric:
                raise ctx.error(f"{where}: {ref} has type {var.type}; only numeric variables "
                                "can be recorded")
            record.append(ref)
    else:
        for inst in instances:
            record.extend(VariableRef(inst.name, v.name)
                          for v in interfaces[inst.name].outputs if v.numeric)
    return list(dict.fromkeys(record))


def _parse_metrics_and_plot(ctx: TableReader, data: Mapping[str, Any], record: Sequence[VariableRef],
                            stop_time: float | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """``[metrics]`` and ``[plot]``, checked against their schemas and the recorded columns
    before any simulation."""
    from .metrics import validate_metrics_spec
    from .plots import validate_plot_spec

    metrics = ctx.table(data, "metrics", "[metrics]")
    plot = ctx.table(data, "plot", "[plot]")
    columns = ["time"] + [str(r) for r in record]
    try:
        validate_metrics_spec(metrics, columns, stop_time)
        validate_plot_spec(plot, columns)
    except ScenarioError as exc:
        raise ctx.error(str(exc)) from None
    return metrics, plot


def _is_pattern(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _unconnected_list(ctx: TableReader, raw: object, iface: FmuInterface, where: str) -> tuple[str, ...]:
    """Validate ``[fmus.<name>] unconnected``: input names or glob patterns matching inputs."""
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(x, str) for x in raw):
        raise ctx.error(f"{where} unconnected must be an array of input names (or glob patterns), "
                        f"not {type_name(raw)} {raw!r}")
    inputs = [v.name for v in iface.inputs]
    for name in raw:
        if _is_pattern(name):
            if not fnmatch.filter(inputs, name):
                raise ctx.error(f"{where} unconnected: pattern '{name}' matches no input of "
                                f"{iface.model_name}; inputs: {', '.join(inputs) or '(none)'}")
            continue
        if name not in inputs:
            var = iface.variables.get(name)
            what = (f"'{name}' is {_describe(var)}, not an input" if var is not None
                    else f"{iface.model_name} has no input '{name}'{close_matches(name, inputs)}")
            raise ctx.error(f"{where} unconnected: {what}")
    return tuple(dict.fromkeys(raw))


def _check_closed_loop(ctx: TableReader, instances: Sequence[InstanceSpec],
                       interfaces: Mapping[str, FmuInterface], connections: Sequence[Connection],
                       events: Sequence[Event]) -> None:
    """Refuse inputs that nothing sets: not connected, no start value, no event, not declared.

    Raises
    ------
    ScenarioError
        Naming every such input (with a close match among the other instances' outputs), or
        an input declared ``unconnected`` that is connected.
    """
    fed = {c.target: c for c in connections}
    by_event = {ev.variable for ev in events}
    open_inputs: list[VariableRef] = []
    for inst in instances:
        where = f"[fmus.{inst.name}] unconnected"
        for name in inst.unconnected:
            ref = VariableRef(inst.name, name)
            if not _is_pattern(name) and ref in fed:
                raise ctx.error(f"{where}: input {ref} is connected (from {fed[ref].source}); "
                                "remove it from the list")
        for var in interfaces[inst.name].inputs:
            ref = VariableRef(inst.name, var.name)
            if (ref in fed or ref in by_event or var.name in inst.parameters
                    or any(fnmatch.fnmatchcase(var.name, pat) for pat in inst.unconnected + OPTIONAL_INPUTS)):
                continue
            open_inputs.append(ref)
    if not open_inputs:
        return
    hints: list[str] = []
    for ref in open_inputs:
        outputs = {f"{other.name}.{v.name}": v.name.lower() for other in instances
                   if other.name != ref.instance for v in interfaces[other.name].outputs}
        by_lower: dict[str, str] = {}
        for full, low in outputs.items():
            by_lower.setdefault(low, full)
        match = difflib.get_close_matches(ref.name.lower(), list(by_lower), n=1, cutoff=0.8)
        if match:
            hints.append(f"{ref} ~ {by_lower[match[0]]}")
    names = ", ".join(map(str, open_inputs))
    insts = sorted({r.instance for r in open_inputs}, key=[i.name for i in instances].index)
    declare = "; ".join(f"[fmus.{n}] unconnected = ["
                        + ", ".join(f'"{r.name}"' for r in open_inputs if r.instance == n) + "]"
                        for n in insts)
    hint = f"; close matches among the outputs: {', '.join(hints)}" if hints else ""
    raise ctx.error(f"open loop: input(s) {names} not connected, not given a start value and not "
                    f"set by an event{hint}; connect them (or map them to their sources' names) "
                    f"or declare them left at their start values: {declare}")


def _describe(var: VariableInfo) -> str:
    return f"a {var.type} with causality {var.causality} and variability {var.variability}"


def _check_kinds(ctx: TableReader, where: str, src: VariableRef, svar: VariableInfo,
                 dst: VariableRef, dvar: VariableInfo) -> None:
    if svar.kind != dvar.kind or not svar.numeric:
        raise ctx.error(f"{where}: cannot connect {src} ({svar.type}) to {dst} ({dvar.type}): "
                        "types differ or are not numeric")


def _sampling_period_problem(instance: str, var: VariableInfo, value: Value | None,
                             h: float) -> str | None:
    """What is wrong with the sampling period of an instance (the numeric parameter ``var``
    that its FMU declares as its ``samplingPeriod``), or None: it must be a finite number > 0
    and an integer multiple of the communication step ``h`` (docs/design.md section 7).
    """
    if (var.causality != "parameter" or var.kind not in ("float", "int")
            or value is None or isinstance(value, (bool, str))):
        return None
    ta, name = float(value), var.name
    if not (math.isfinite(ta) and ta > 0.0):
        return f"the sampling period {name} = {ta!r} s of instance {instance} must be > 0"
    n = on_grid(ta, h)
    if n is None or n < 1:
        return (f"communication step h = {h!r} s does not divide {name} = {ta!r} s of instance "
                f"{instance} ({name}/h = {ta / h!r}); choose step_size = {name}/N for an integer N >= 1")
    return None


def check_compatibility(scenario: Scenario, interfaces: Mapping[str, FmuInterface]) -> None:
    """Checks that need the FMUs of every instance (also run by the master before it starts).

    * the step grid: ``stop_time`` and every event time are multiples of ``step_size``;
    * sampling periods: an instance whose FMU declares a sampling period
      (:attr:`FmuInterface.declared` ``samplingPeriod``, e.g. ``Ta``; start value or the
      scenario's value) needs ``Ta / step_size`` to be an integer (relative tolerance
      :data:`GRID_RTOL`);
    * fingerprints: every FMU that declares a model fingerprint (``modelFingerprint``, a String
      constant such as ``model_sha256``) must declare the same value (FMUs in one process share
      one Python interpreter, so their bundled model modules must be identical; docs/design.md
      section 10), and a Python module bundled by several FMUs (their ``bundleFingerprint``)
      must have the same SHA-256 in each (:func:`orchestrator.fmu_build.embedding.bundle_mismatch`);
    * units: connected variables have the same unit (a mapping converts between units, :mod:`orchestrator.mapping`).

    Raises
    ------
    ScenarioError
    """
    h = scenario.step_size
    if on_grid(scenario.stop_time, h) != scenario.n_steps:
        raise ScenarioError(f"stop_time = {scenario.stop_time!r} s is not {scenario.n_steps} "
                            f"steps of {h!r} s")
    for ev in scenario.events:
        if not 0 <= ev.step <= scenario.n_steps:
            raise ScenarioError(f"event {ev.variable} at step {ev.step} lies outside the run "
                                f"(0..{scenario.n_steps})")
    for inst in scenario.instances:
        var = interfaces[inst.name].declared_variable("samplingPeriod")
        if var is None:
            continue
        problem = _sampling_period_problem(inst.name, var, inst.parameters.get(var.name, var.start_value()), h)
        if problem:
            raise ScenarioError(problem)
    hashes: dict[str, tuple[str, str]] = {}
    for inst in scenario.instances:
        var = interfaces[inst.name].declared_variable("modelFingerprint")
        if var is not None and var.kind == "string" and var.variability == "constant" and var.start is not None:
            hashes[inst.name] = (var.name, var.start)
    if len({v for _, v in hashes.values()}) > 1:
        listing = ", ".join(f"{n} ({interfaces[n].path.name}): {v[:16]}" for n, (_, v) in hashes.items())
        names = "/".join(sorted({name for name, _ in hashes.values()}))
        raise ScenarioError(f"the FMUs bundle different models ({names} differs: {listing}); "
                            "FMUs in one process share one Python interpreter, so they must be "
                            "built from one checkout (run `orchestrate build`)")
    from maglev_fmi import parse_bundle_listing

    from .fmu_build.embedding import bundle_mismatch

    bundles = {inst.name: (interfaces[inst.name].path.name, parse_bundle_listing(var.start))
               for inst in scenario.instances
               if (var := interfaces[inst.name].declared_variable("bundleFingerprint")) is not None
               and var.kind == "string" and var.variability == "constant" and var.start}
    mismatch = bundle_mismatch(bundles)
    if mismatch:
        raise ScenarioError(mismatch)
    _check_connection_units(scenario, interfaces)


def _check_connection_units(scenario: Scenario, interfaces: Mapping[str, FmuInterface]) -> None:
    """Refuse connections whose ends have different units (:mod:`orchestrator.mapping`).

    ``interfaces`` are the interfaces as the scenario sees them (after mapping).  Connections
    with a unit on one end only, or none, are accepted (many FMUs declare no units).

    Raises
    ------
    ScenarioError
    """
    units: dict[str, UnitDef] | None = None
    for c in scenario.connections:
        su = interfaces[c.source.instance].variables[c.source.name].unit
        du = interfaces[c.target.instance].variables[c.target.name].unit
        if not su or not du or su == du:
            continue
        if units is None:
            units = unit_table(inst.fmu for inst in scenario.instances)
        a, b = units.get(su), units.get(du)
        if a is None or b is None:
            unknown = su if a is None else du
            raise ScenarioError(f"connection {c}: units {su!r} and {du!r} differ and "
                                f"{unknown!r} is not defined by any FMU")
        if a.exponents != b.exponents:
            raise ScenarioError(f"connection {c}: {c.source} is in {su} ({a.dimension()}), {c.target} "
                                f"in {du} ({b.dimension()}): different quantities")
        if (a.factor, a.offset) != (b.factor, b.offset):
            raise ScenarioError(f"connection {c}: {c.source} is in {su}, {c.target} in {du} "
                                f"(factor {a.factor / b.factor:g}); declare a mapping with "
                                f"unit = {du!r} in [fmus.{c.source.instance}.map] or "
                                f"unit = {su!r} in [fmus.{c.target.instance}.map]")
