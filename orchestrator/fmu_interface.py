"""An FMU's interface as its ``modelDescription.xml`` declares it: typed, frozen dataclasses.

:func:`read_interface` reads the model description (with :func:`fmpy.read_model_description`)
into an :class:`FmuInterface` of :class:`VariableInfo`; :func:`coerce_value` converts a value
given in a file or on the command line to a variable's Python type.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeAlias

from .errors import ScenarioError
from .schema import close_matches, one_line, type_name
from .version import ANNOTATION_ELEMENT, ANNOTATION_TOOL

__all__ = ["INT_RANGES", "Value", "VariableInfo", "FmuInterface", "read_interface", "coerce_value"]

#: A start or event value as it comes from TOML (after type coercion for the variable).
Value: TypeAlias = float | int | bool | str

_FLOAT_TYPES = frozenset({"Real", "Float64", "Float32"})
_INT_TYPES = frozenset({"Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                        "UInt32", "Int64", "UInt64"})
_BOOL_TYPES = frozenset({"Boolean"})
_STRING_TYPES = frozenset({"String"})


@dataclass(frozen=True)
class VariableInfo:
    """One scalar variable of an FMU, as declared in its ``modelDescription.xml``.

    Attributes
    ----------
    name : str
    value_reference : int
    type : str
        FMI type name: ``Real``, ``Integer``, ``Boolean``, ``String``, ``Enumeration``
        (FMI 2.0) or ``Float64``, ``Int32``, ... (FMI 3.0).
    causality : str
        ``parameter``, ``calculatedParameter``, ``input``, ``output``, ``local``,
        ``independent`` (FMI 3.0 also ``structuralParameter``).
    variability : str
        ``constant``, ``fixed``, ``tunable``, ``discrete`` or ``continuous``.
    start : str or None
        The ``start`` attribute as written in the XML.
    description : str
    unit : str or None
        The variable's unit (its own or its declared type's), if any.
    items : tuple of (str, int)
        An Enumeration's items (name, value) from its declared type; empty otherwise.
    min, max : str or None
        The ``min`` and ``max`` attributes as written in the XML (the variable's own or its
        declared type's); :func:`coerce_value` refuses values outside them.
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    start: str | None
    description: str = ""
    unit: str | None = None
    items: tuple[tuple[str, int], ...] = ()
    min: str | None = None
    max: str | None = None

    @property
    def kind(self) -> str:
        """``"float"``, ``"int"``, ``"bool"``, ``"string"`` or ``"other"``."""
        if self.type in _FLOAT_TYPES:
            return "float"
        if self.type in _INT_TYPES:
            return "int"
        if self.type in _BOOL_TYPES:
            return "bool"
        if self.type in _STRING_TYPES:
            return "string"
        return "other"

    @property
    def numeric(self) -> bool:
        """True for the kinds the master can connect and record (float, int, bool)."""
        return self.kind in ("float", "int", "bool")

    def start_value(self) -> Value | None:
        """The start value parsed to the variable's Python type (``None`` if absent)."""
        if self.start is None:
            return None
        try:
            return coerce_value(self, self.start, "start")
        except ScenarioError:
            return None


@dataclass(frozen=True)
class FmuInterface:
    """What the master and the validation need of an FMU's ``modelDescription.xml``.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    model_name, model_identifier, guid, generation_tool : str
    variables : Mapping[str, VariableInfo]
        By name, in the order of the XML.
    declared : Mapping[str, str]
        What the FMU declares for the master to check, by the names of the variables that carry
        it: the attributes of its ``maglev-shaft-fmi`` tool annotation (FMI 2.0
        ``<VendorAnnotations>``, FMI 3.0 ``<Annotations>``; :data:`ANNOTATION_TOOL`),
        empty for an FMU without one.  Keys: ``samplingPeriod`` (the parameter the communication
        step must divide), ``modelFingerprint`` and ``bundleFingerprint`` (String constants that
        must agree between the FMUs of one process).
    """

    path: Path
    fmi_version: str
    model_name: str
    model_identifier: str
    guid: str
    generation_tool: str
    variables: Mapping[str, VariableInfo]
    declared: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

    def declared_variable(self, key: str) -> VariableInfo | None:
        """The variable that :attr:`declared` names under ``key``, or ``None`` (no such
        declaration, or it names no variable of the FMU)."""
        name = self.declared.get(key)
        return None if name is None else self.variables.get(name)

    def by_causality(self, causality: str) -> list[VariableInfo]:
        """Variables of one causality, in XML order."""
        return [v for v in self.variables.values() if v.causality == causality]

    @property
    def outputs(self) -> list[VariableInfo]:
        """Output variables in XML order."""
        return self.by_causality("output")

    @property
    def inputs(self) -> list[VariableInfo]:
        """Input variables in XML order."""
        return self.by_causality("input")


_INTERFACE_CACHE: dict[tuple[Path, int, int], FmuInterface] = {}


def _unit_of(v: Any) -> str | None:
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return str(unit) if unit else None


def read_interface(path: Path) -> FmuInterface:
    """Read an FMU's model description (cached by path, size and modification time).

    Raises
    ------
    ScenarioError
        If the file is not a readable FMU, has no co-simulation interface or is neither
        FMI 2.0 nor 3.0.
    """
    from fmpy import read_model_description

    path = Path(path).resolve()
    try:
        st = path.stat()
    except OSError as exc:
        raise ScenarioError(f"cannot read FMU {path}: {exc}") from None
    key = (path, st.st_size, st.st_mtime_ns)
    cached = _INTERFACE_CACHE.get(key)
    if cached is not None:
        return cached
    if path.is_file():
        from .archives import check_archive

        check_archive(path)          # before fmpy opens it (ArchiveError is a ScenarioError)
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises many kinds
        raise ScenarioError(f"cannot read the modelDescription.xml of {path}: "
                            f"{one_line(str(exc))}") from None
    if md.fmiVersion not in ("2.0", "3.0"):
        raise ScenarioError(f"FMU {path} is FMI {md.fmiVersion}; only FMI 2.0 and 3.0 "
                            "co-simulation FMUs are supported")
    if md.coSimulation is None:
        raise ScenarioError(f"FMU {path} has no co-simulation interface")
    variables: dict[str, VariableInfo] = {}
    for v in md.modelVariables:
        if getattr(v, "dimensions", None):
            continue  # FMI 3.0 arrays: not supported by this master, skipped
        variables[v.name] = VariableInfo(
            name=v.name, value_reference=int(v.valueReference), type=str(v.type),
            causality=str(v.causality or "local"), variability=str(v.variability or "continuous"),
            start=None if v.start is None else str(v.start), description=str(v.description or ""),
            unit=_unit_of(v), items=_items_of(v), min=_limit_of(v, "min"), max=_limit_of(v, "max"))
    iface = FmuInterface(path=path, fmi_version=md.fmiVersion, model_name=str(md.modelName),
                         model_identifier=str(md.coSimulation.modelIdentifier), guid=str(md.guid),
                         generation_tool=str(md.generationTool or ""),
                         variables=MappingProxyType(variables),
                         declared=MappingProxyType(_tool_annotation(path)))
    _INTERFACE_CACHE[key] = iface
    return iface




def _tool_annotation(path: Path) -> dict[str, str]:
    """The attributes of the ``<Interface>`` in the FMU's ``maglev-shaft-fmi`` annotation (FMI 2.0
    ``<VendorAnnotations><Tool name>``, FMI 3.0 ``<Annotations><Annotation type>``), ``{}`` if
    it has none.  FMPy's model description does not keep annotations, so the XML is read here
    (after FMPy has read and validated it)."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        if path.is_dir():
            text = (path / "modelDescription.xml").read_bytes()
        else:
            with zipfile.ZipFile(path) as zf:
                text = zf.read("modelDescription.xml")
        root = ET.fromstring(text)
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return {}
    for tool in [*root.findall("VendorAnnotations/Tool"), *root.findall("Annotations/Annotation")]:
        if ANNOTATION_TOOL in (tool.get("name"), tool.get("type")):
            element = tool.find(ANNOTATION_ELEMENT)
            return dict(element.attrib) if element is not None else {}
    return {}


def _limit_of(v: Any, which: str) -> str | None:
    """The ``min`` or ``max`` of a scalar variable, its own or its declared type's (``None``: none)."""
    limit = getattr(v, which, None)
    if limit is None and getattr(v, "declaredType", None) is not None:
        limit = getattr(v.declaredType, which, None)
    return None if limit is None else str(limit)


#: the range of each FMI integer type (FMI 2.0: Integer and Enumeration are fmi2Integer, a C int)
INT_RANGES: dict[str, tuple[int, int]] = {
    "Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
    "UInt16": (0, 2**16 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}


def _in_range(var: VariableInfo, value: int | float, given: object, what: str) -> None:
    """Refuse ``value`` outside the range of ``var``'s integer type or outside its declared
    ``min`` and ``max`` (one line naming the key, the value and the range)."""
    if var.kind == "int" and var.type in INT_RANGES:
        lo, hi = INT_RANGES[var.type]
        if not lo <= value <= hi:
            raise ScenarioError(f"{what}: {given!r} is outside the range of {var.type} variable "
                                f"{var.name} ({lo} ... {hi})")
    bounds: list[tuple[str, float]] = []
    for which, text in (("min", var.min), ("max", var.max)):
        if text is not None:
            try:
                bounds.append((which, float(text)))
            except ValueError:
                continue
    limits = dict(bounds)
    low, high = limits.get("min", -math.inf), limits.get("max", math.inf)
    if value < low or value > high:      # NaN passes: the FMU decides (it refuses non-finite values)
        shown = (f"{var.min if var.min is not None else '-inf'} ... "
                 f"{var.max if var.max is not None else 'inf'}")
        raise ScenarioError(f"{what}: {given!r} is outside the declared range of {var.name} "
                            f"(min ... max = {shown}{' ' + var.unit if var.unit else ''})")


def _enumeration_value(var: VariableInfo, value: object, what: str, bad: ScenarioError) -> int:
    """An Enumeration's value from an item name (``"quasi_continuous"``) or its number (1)."""
    names = dict(var.items)
    listing = ", ".join(f"{n} ({v})" for n, v in var.items)
    if isinstance(value, str) and value.strip() in names:
        return names[value.strip()]
    number: float | None = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise ScenarioError(f"{what}: {value!r} is not an item of the Enumeration {var.name}"
                                f"{close_matches(value.strip(), names)}; items: {listing}") from None
    if number is None:
        raise bad
    if number.is_integer() and int(number) in names.values():
        return int(number)
    shown = int(number) if number.is_integer() else number
    raise ScenarioError(f"{what}: {shown} is not an item of the Enumeration {var.name}; items: {listing} "
                        "(give the name or the number)")


def _items_of(v: Any) -> tuple[tuple[str, int], ...]:
    """``(name, value)`` of the items of an Enumeration variable's declared type (FMI 2.0/3.0)."""
    if str(v.type) != "Enumeration":
        return ()
    declared = getattr(v, "declaredType", None)
    return tuple((str(i.name), int(i.value)) for i in getattr(declared, "items", None) or ())


def _integer(value: object, bad: ScenarioError) -> int:
    """An integer from TOML or the command line: an int, an integral float (``1e8``), or a text
    of either (``"4294967307"`` read exactly, not through a float); ``bad`` otherwise."""
    if isinstance(value, bool):
        raise bad
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            pass
        try:
            f = float(value)
        except ValueError:
            raise bad from None
        if f.is_integer():
            return int(f)
    raise bad


def coerce_value(var: VariableInfo, value: object, what: str) -> Value:
    """Convert a TOML/CLI value to the Python type of ``var`` (raises ScenarioError).

    Integers must lie in the range of the variable's FMI type (fmi2Integer: -2^31 ... 2^31-1)
    and every number within the variable's declared ``min`` and ``max``; a float that is not
    integral is refused for an integer variable."""
    kind = var.kind
    bad = ScenarioError(f"{what}: {var.type} variable {var.name} cannot take "
                        f"{type_name(value)} {value!r}")
    if kind == "float":
        if isinstance(value, bool):
            raise bad
        if isinstance(value, (int, float)):
            number = float(value)
        elif isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                raise bad from None
        else:
            raise bad
        _in_range(var, number, value, what)
        return number
    if kind == "int" and var.items:
        item = _enumeration_value(var, value, what, bad)
        _in_range(var, item, value, what)
        return item
    if kind == "int":
        integer = _integer(value, bad)
        _in_range(var, integer, value, what)
        return integer
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, (int, float)) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "0", "1"):
            return value.strip().lower() in ("true", "1")
        raise bad
    if kind == "string":
        if isinstance(value, str):
            return value
        raise bad
    raise ScenarioError(f"{what}: variable {var.name} has type {var.type}, which this master "
                        "cannot set")
