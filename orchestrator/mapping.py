"""Declared variable mappings: run any plant FMU in place of ours (scenario ``[fmus.X.map]``).

A scenario can present an FMU under the names and units the other instances expect::

    [fmus.plant]
    fmu = "vendor/AcmeShaft.fmu"
    [fmus.plant.map]
    # scenario name = the FMU's variable, or a table:
    #   variable = "<FMU variable>"       required
    #   unit     = "<unit the scenario sees>"   default: the FMU variable's unit
    #   sign     = 1 or -1                default 1
    #   offset   = <number, in the FMU variable's unit>   default 0
    Y_mv   = { variable = "gap_A_y", unit = "m", sign = -1, offset = 250.0 }   # um, axis flipped
    i_vy_p = { variable = "I_A_up", unit = "A" }                              # mA
    omega  = "shaft_speed"                                                     # a plain rename

Meaning, for every mapped variable ``x`` (scenario side) and its FMU variable ``v``::

    v = offset + sign * (f_x / f_v) * x          (f: the SI factor of a unit, e.g. um -> 1e-6)

so an output is read as ``x = (v - offset) / k`` and an input, parameter or event value is
written as ``v = offset + k * x`` with ``k = sign * f_x / f_v``.  The two units must have the
same SI dimension.  The mapped FMU variable is known to the scenario only under its new name;
every other variable keeps its own name.  Unit definitions come from the FMUs'
``UnitDefinitions`` and, for names they do not define, from :data:`maglev_fmi.UNIT_DEFINITIONS`.

The scenario validation (:func:`orchestrator.scenario.check_compatibility`, run again by the
master) refuses every connection whose two ends have units that differ: a different dimension, or
the same dimension with another factor (then a mapping is the fix, and the message says so).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .errors import ScenarioError
from .fmu_interface import FmuInterface
from .schema import IDENTIFIER, check_keys, close_matches

__all__ = ["VariableMap", "UnitDef", "parse_mapping", "mapped_interface", "connection_transform", "fmu_value",
           "check_mapped_causality",
           "fmu_units", "unit_table"]

_KEYS = ("variable", "unit", "sign", "offset")
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class UnitDef:
    """A unit: SI exponents (in the order of :data:`_BASE`), factor and offset to SI."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    def dimension(self) -> str:
        """Readable SI dimension, e.g. ``"kg.m.s-2"`` (``"1"`` if dimensionless)."""
        parts = [b if e == 1 else f"{b}{e}" for b, e in zip(_BASE, self.exponents, strict=True) if e]
        return ".".join(parts) or "1"


@dataclass(frozen=True)
class VariableMap:
    """One mapped variable (see the module docstring for the formula).

    Attributes
    ----------
    name : str
        Name the scenario uses.
    variable : str
        The FMU's variable.
    unit : str or None
        Unit the scenario sees.
    fmu_unit : str or None
        Unit of the FMU's variable.
    sign : float
        +1 or -1.
    offset : float
        In the FMU variable's unit.
    scale : float
        ``k = sign * f_unit / f_fmu_unit``.
    """

    name: str
    variable: str
    unit: str | None
    fmu_unit: str | None
    sign: float = 1.0
    offset: float = 0.0
    scale: float = 1.0

    @property
    def is_identity(self) -> bool:
        """True if values pass unchanged (a rename at most)."""
        return self.scale == 1.0 and self.offset == 0.0

    def to_fmu(self, value: float) -> float:
        """Scenario value -> FMU value."""
        return self.offset + self.scale * value

    def from_fmu(self, value: float) -> float:
        """FMU value -> scenario value."""
        return (value - self.offset) / self.scale

    def describe(self) -> str:
        """E.g. ``"Y_mv [m] = (gap_A_y [um] - 250) / -1e+06"``."""
        text = f"{self.name} [{self.unit or '-'}] <- {self.variable} [{self.fmu_unit or '-'}]"
        if not self.is_identity:
            text += f" (fmu = {self.offset:g} + {self.scale:g} * scenario)"
        return text


# ----------------------------------------------------------------------------- units
@functools.lru_cache(maxsize=64)
def _fmu_units_cached(path: str, size: int, mtime: int) -> Mapping[str, UnitDef]:
    from fmpy import read_model_description

    md = read_model_description(path)
    units: dict[str, UnitDef] = {}
    for u in md.unitDefinitions:
        if not u.name:                   # a unit without a name cannot be referenced
            continue
        base = u.baseUnit
        if base is None:
            units[u.name] = UnitDef(u.name, (0,) * len(_BASE))
        else:
            units[u.name] = UnitDef(u.name, tuple(int(getattr(base, b, 0) or 0) for b in _BASE),
                                    float(base.factor), float(base.offset))
    return MappingProxyType(units)


def fmu_units(path: Path) -> Mapping[str, UnitDef]:
    """The ``UnitDefinitions`` of an FMU (cached by path, size and modification time)."""
    st = Path(path).stat()
    return _fmu_units_cached(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


def _builtin_units() -> dict[str, UnitDef]:
    try:
        from maglev_fmi import UNIT_DEFINITIONS
    except ImportError:  # pragma: no cover - the adapter is part of this distribution
        return {}
    return {name: UnitDef(name, tuple(int(d.get(b, 0)) for b in _BASE), float(d.get("factor", 1.0)))
            for name, d in UNIT_DEFINITIONS.items()}


def unit_table(paths: Any) -> dict[str, UnitDef]:
    """Units known to a scenario: the project's table, overridden by the FMUs' definitions."""
    table = _builtin_units()
    for path in paths:
        table.update(fmu_units(path))
    return table


def _scale(name: str, unit: str | None, fmu_unit: str | None, sign: float,
           units: Mapping[str, UnitDef], where: str) -> float:
    if unit == fmu_unit or unit is None or fmu_unit is None:
        if (unit is None) != (fmu_unit is None):
            missing = "the FMU variable declares no unit" if fmu_unit is None else "no unit is given"
            raise ScenarioError(f"{where}: unit {unit or fmu_unit!r} cannot be converted: {missing}; "
                                "give both units or neither")
        return sign
    for u in (unit, fmu_unit):
        if u not in units:
            raise ScenarioError(f"{where}: unit {u!r} is not defined by any FMU of the scenario"
                                f"{close_matches(u, units)}")
    a, b = units[unit], units[fmu_unit]
    if a.exponents != b.exponents:
        raise ScenarioError(f"{where}: {name} [{unit}] has dimension {a.dimension()}, the FMU "
                            f"variable [{fmu_unit}] has dimension {b.dimension()}")
    if a.offset or b.offset:
        raise ScenarioError(f"{where}: units with an offset ({unit}, {fmu_unit}) are not supported; "
                            "use the same unit and an explicit offset")
    return sign * a.factor / b.factor


# ----------------------------------------------------------------------------- parsing
def parse_mapping(table: Mapping[str, Any], iface: FmuInterface, instance: str,
                  units: Mapping[str, UnitDef]) -> dict[str, VariableMap]:
    """Validate the ``[fmus.<instance>.map]`` table against the FMU's interface.

    Parameters
    ----------
    table : mapping
        ``{scenario name: FMU variable name or {variable, unit, sign, offset}}``.
    iface : FmuInterface
        The FMU's own interface.
    instance : str
        For messages.
    units : mapping
        From :func:`unit_table`.

    Returns
    -------
    dict[str, VariableMap]
        By scenario name, in table order.

    Raises
    ------
    ScenarioError
        Unknown keys or variables (with close matches), a variable mapped twice, a name that
        collides with another variable of the FMU, a non-numeric sign/offset, sign not +-1,
        scale or offset on a non-real variable, incompatible units.
    """
    out: dict[str, VariableMap] = {}
    used: dict[str, str] = {}
    base_where = f"[fmus.{instance}.map]"
    for name, entry in table.items():
        where = f"{base_where} {name}"
        if not IDENTIFIER.match(str(name)):
            raise ScenarioError(f"{where}: the scenario name must be an identifier")
        if isinstance(entry, str):
            entry = {"variable": entry}
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where}: expected an FMU variable name or a table with keys "
                                f"{', '.join(_KEYS)}, not {entry!r}")
        check_keys(entry, _KEYS, where)
        variable = entry.get("variable")
        if not isinstance(variable, str):
            raise ScenarioError(f"{where}: missing key 'variable' (the FMU's variable name)")
        var = iface.variables.get(variable)
        if var is None:
            raise ScenarioError(f"{where}: {iface.model_name} has no variable '{variable}'"
                                f"{close_matches(variable, iface.variables)}")
        if variable in used:
            raise ScenarioError(f"{where}: {iface.model_name}.{variable} is already mapped as {used[variable]}")
        used[variable] = name
        sign = entry.get("sign", 1)
        offset = entry.get("offset", 0.0)
        for key, value in (("sign", sign), ("offset", offset)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ScenarioError(f"{where}: {key} must be a finite number, not {value!r}")
        if sign not in (1, -1):
            raise ScenarioError(f"{where}: sign must be 1 or -1, not {sign!r}")
        unit = entry.get("unit", var.unit)
        if unit is not None and not isinstance(unit, str):
            raise ScenarioError(f"{where}: unit must be a string, not {unit!r}")
        if var.kind != "float" and (sign != 1 or offset != 0 or unit != var.unit):
            raise ScenarioError(f"{where}: {iface.model_name}.{variable} is a {var.type}: only a "
                                "rename is possible (no unit, sign or offset)")
        scale = _scale(name, unit, var.unit, float(sign), units, where) if var.kind == "float" else 1.0
        out[name] = VariableMap(name=name, variable=variable, unit=unit, fmu_unit=var.unit,
                                sign=float(sign), offset=float(offset), scale=scale)
    renamed = {m.variable for m in out.values()}
    for name in out:
        if name in iface.variables and name not in renamed:
            raise ScenarioError(f"{base_where} {name}: {iface.model_name} has a variable of that name "
                                "itself; map that one too or choose another name")
    return out


def mapped_interface(iface: FmuInterface, mapping: Mapping[str, VariableMap]) -> FmuInterface:
    """``iface`` as the scenario sees it: mapped variables under their scenario names and units."""
    if not mapping:
        return iface
    import dataclasses

    by_fmu = {m.variable: m for m in mapping.values()}
    variables = {}
    for var in iface.variables.values():
        m = by_fmu.get(var.name)
        if m is None:
            variables[var.name] = var
        else:
            start = var.start
            if start is not None and var.kind == "float" and not m.is_identity:
                try:
                    start = repr(m.from_fmu(float(start)))
                except ValueError:
                    pass
            variables[m.name] = dataclasses.replace(var, name=m.name, unit=m.unit, start=start,
                                                    description=f"{var.description} "
                                                                f"(mapped: {m.describe()})".strip())
    declared = {key: by_fmu[name].name if name in by_fmu else name for key, name in iface.declared.items()}
    return FmuInterface(path=iface.path, fmi_version=iface.fmi_version, model_name=iface.model_name,
                        model_identifier=iface.model_identifier, guid=iface.guid,
                        generation_tool=iface.generation_tool, variables=MappingProxyType(variables),
                        declared=MappingProxyType(declared))


def fmu_value(mapping: Mapping[str, VariableMap], name: str, value: Any) -> Any:
    """A start or event value for the scenario variable ``name``, converted for the FMU."""
    vmap = mapping.get(name)
    if vmap is None or vmap.is_identity or isinstance(value, (bool, str)):
        return value
    return vmap.to_fmu(float(value))


def connection_transform(source: VariableMap | None,
                         target: VariableMap | None) -> tuple[float, float] | None:
    """``(factor, offset)`` with ``fmu target value = factor * fmu source value + offset``
    for a connection between (possibly) mapped variables; ``None`` for the identity."""
    a, b = 1.0, 0.0  # scenario value = a * source + b
    if source is not None:
        a, b = 1.0 / source.scale, -source.offset / source.scale
    if target is not None:
        a, b = target.scale * a, target.scale * b + target.offset
    return None if (a == 1.0 and b == 0.0) else (a, b)


def check_mapped_causality(mappings: Mapping[str, Mapping[str, VariableMap]],
                           interfaces: Mapping[str, FmuInterface]) -> None:
    """A mapped name that another instance uses must have the causality that fits it.

    ``plant.Y_mv`` mapped to an FMU input, while ``controller.Y_mv`` is an input too, would
    leave the controller's input unconnected without a word; this says so instead.

    Parameters
    ----------
    mappings : mapping
        Instance name -> its mapping (only instances with a mapping need to be given).
    interfaces : mapping
        Instance name -> interface as the scenario sees it (after mapping).

    Raises
    ------
    ScenarioError
    """
    for inst, mapping in mappings.items():
        iface = interfaces[inst]
        for name, vmap in mapping.items():
            mine = iface.variables[name].causality
            for other, oface in interfaces.items():
                peer = oface.variables.get(name) if other != inst else None
                if peer is None or peer.causality not in ("input", "output"):
                    continue
                wanted = "output" if peer.causality == "input" else "input"
                if mine != wanted:
                    raise ScenarioError(
                        f"[fmus.{inst}.map] {name}: {inst}.{name} ({iface.model_name}.{vmap.variable}) "
                        f"is an {mine}, but {other}.{name} needs an {wanted} (it is an "
                        f"{peer.causality}); map an {wanted} of {iface.model_name} to {name}")
