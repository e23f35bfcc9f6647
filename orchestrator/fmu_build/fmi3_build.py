"""FMI 3.0 co-simulation variants of the project's FMUs (``orchestrate build --fmi3``).

An FMI 3.0 variant is its FMI 2.0 twin (:func:`orchestrator.fmu_build.build.build_fmu`) with

* ``modelDescription.xml`` in FMI 3.0 form (:func:`fmi3_model_description`), converted from
  the twin's, which the build writes from the slave's declarations: so both carry the same
  variables, value references, units, ranges, start values, causalities, variabilities,
  ``<ModelStructure>`` dependencies and GUID (``instantiationToken``);
* the native wrapper under ``binaries/x86_64-linux/`` (FMI 3.0's platform folder): the same
  bridge, and the loader compiled with ``MAGLEV_FMI3``, which exports the FMI 3.0 functions
  (``orchestrator/fmu_build/native/loader_fmi3.c``; :func:`orchestrator.fmu_build.native_build.build_fmi3_loader`);
* every ``resources/`` file unchanged (the same Python slave, the same compiled kernels).

The variant is opt-in: the FMI 2.0 FMUs and their results stay as they are.  It goes to its own
folder (:func:`orchestrator.fmu_build.build.default_fmi3_build_dir`) under the same file names, so that a master reads
either set with ``--fmu-dir``.
"""
from __future__ import annotations

from typing import Mapping
from xml.dom import minidom
from xml.etree import ElementTree as ET

__all__ = ["fmi3_model_description", "fmi3_entries"]

#: FMI 2.0 type element -> FMI 3.0 variable element
_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration",
          "Boolean": "Boolean", "String": "String"}
#: attributes of a type element that FMI 3.0 keeps on the variable (String's start: <Start>)
_TYPE_ATTRIBUTES = ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity",
                    "min", "max", "nominal", "unbounded", "start")
#: root attributes FMI 3.0 keeps (guid becomes instantiationToken)
_ROOT_ATTRIBUTES = ("modelName", "description", "author", "version", "copyright", "license",
                    "generationTool", "generationDateAndTime", "variableNamingConvention")


def fmi3_model_description(fmi2_xml: bytes) -> bytes:
    """The FMI 3.0 ``modelDescription.xml`` of an FMI 2.0 co-simulation one.

    Element by element (FMI 3.0 sections 2.4.1-2.4.8): ``guid`` -> ``instantiationToken``;
    ``<CoSimulation>`` with the FMI 3.0 flags (no event mode, no intermediate update, no early
    return; FMU state get/set and serialization as the twin declares them);
    ``<UnitDefinitions>`` and ``<DefaultExperiment>`` as they are; enumeration
    ``<SimpleType>`` -> ``<EnumerationType>``; each ``<ScalarVariable>`` with its type element
    -> one ``<Float64>``, ``<Int32>``, ``<Enumeration>``, ``<Boolean>`` or ``<String>`` (start
    in ``<Start value=...>``) carrying the same attributes, ``continuous`` variability of a
    non-Float64 variable -> ``discrete`` (FMI 3.0 allows ``continuous`` for floats only);
    an independent variable ``time`` (FMI 3.0 requires one);
    ``<ModelStructure>``: ``<Outputs>``/``<InitialUnknowns>`` ``<Unknown index>`` ->
    ``<Output>``/``<InitialUnknown valueReference>``, dependencies as value references
    (FMI 2.0 lists indices into ``<ModelVariables>``); ``<VendorAnnotations>``' ``<Tool name>``
    -> ``<Annotations>``' ``<Annotation type>``, with the same content.

    Raises
    ------
    ValueError
        If ``fmi2_xml`` is not an FMI 2.0 co-simulation model description, or holds an
        element this conversion does not know (so that nothing is dropped silently).
    """
    root = ET.fromstring(fmi2_xml)
    cosim = root.find("CoSimulation")
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") != "2.0" or cosim is None:
        raise ValueError("not an FMI 2.0 co-simulation modelDescription.xml")
    out = ET.Element("fmiModelDescription", fmiVersion="3.0")
    for key in _ROOT_ATTRIBUTES[:1]:
        out.set(key, root.get(key, ""))
    out.set("instantiationToken", root.get("guid", ""))
    for key in _ROOT_ATTRIBUTES[1:]:
        if root.get(key) is not None:
            out.set(key, root.get(key, ""))
    ET.SubElement(out, "CoSimulation", {
        "modelIdentifier": cosim.get("modelIdentifier", ""),
        "needsExecutionTool": cosim.get("needsExecutionTool", "false"),
        "canBeInstantiatedOnlyOncePerProcess": cosim.get("canBeInstantiatedOnlyOncePerProcess", "false"),
        "canGetAndSetFMUState": cosim.get("canGetAndSetFMUstate", "false"),
        # as the twin: the wrapper serializes what the slave's _fmu_state_to_bytes can encode
        "canSerializeFMUState": cosim.get("canSerializeFMUstate", "false"),
        "canHandleVariableCommunicationStepSize":
            cosim.get("canHandleVariableCommunicationStepSize", "false"),
        "hasEventMode": "false", "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false", "canReturnEarlyAfterIntermediateUpdate": "false"})
    known = {"CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
             "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure"}
    unknown = sorted({c.tag for c in root} - known)
    if unknown:
        raise ValueError(f"modelDescription.xml elements without an FMI 3.0 conversion: {unknown}")
    units = root.find("UnitDefinitions")
    if units is not None:
        out.append(units)
    types = root.find("TypeDefinitions")
    if types is not None:
        out.append(_type_definitions(types))
    categories = root.find("LogCategories")
    if categories is not None:
        for c in categories:
            if c.get("description"):
                c.set("description", c.get("description", "").replace("fmi2", "fmi3"))
        out.append(categories)
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        out.append(experiment)
    scalars = list(root.iter("ScalarVariable"))
    vr_of = {i + 1: sv.get("valueReference", "") for i, sv in enumerate(scalars)}
    variables = ET.SubElement(out, "ModelVariables")
    # FMI 3.0 requires exactly one independent variable (FMI 2.0 lets it be implicit): time,
    # one more than the largest value reference, where the native wrapper answers
    # fmi3GetFloat64 with the current communication point (maglev_fmi.ModelSlave._time_reference)
    time_vr = max((int(sv.get("valueReference", "0")) for sv in scalars), default=-1) + 1
    ET.SubElement(variables, "Float64", name="time", valueReference=str(time_vr),
                  causality="independent", variability="continuous", unit="s",
                  description="simulation time (the communication point of fmi3DoStep)")
    if units is None:
        units = ET.Element("UnitDefinitions")
        out.insert(1, units)
    if "s" not in {u.get("name") for u in units}:
        ET.SubElement(ET.SubElement(units, "Unit", name="s"), "BaseUnit", s="1")
    for sv in scalars:
        variables.append(_variable(sv, vr_of))
    structure = ET.SubElement(out, "ModelStructure")
    fmi2_structure = root.find("ModelStructure")
    for group, tag in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                       ("InitialUnknowns", "InitialUnknown")):
        element = fmi2_structure.find(group) if fmi2_structure is not None else None
        for unknown_el in element if element is not None else ():
            attrs = {"valueReference": vr_of[int(unknown_el.get("index", "0"))]}
            deps = unknown_el.get("dependencies")
            if deps is not None:
                attrs["dependencies"] = " ".join(vr_of[int(i)] for i in deps.split())
            if unknown_el.get("dependenciesKind") is not None:
                attrs["dependenciesKind"] = unknown_el.get("dependenciesKind", "")
            ET.SubElement(structure, tag, attrs)
    vendor = root.find("VendorAnnotations")
    if vendor is not None:              # <Tool name> -> <Annotation type>, after <ModelStructure>
        annotations = ET.SubElement(out, "Annotations")
        for tool in vendor:
            annotation = ET.SubElement(annotations, "Annotation", type=tool.get("name", ""))
            annotation.extend(list(tool))
    pretty = minidom.parseString(ET.tostring(out, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(line for line in pretty.splitlines() if line.strip()) + b"\n"


def _type_definitions(types: ET.Element) -> ET.Element:
    out = ET.Element("TypeDefinitions")
    for simple in types:
        enum = simple.find("Enumeration")
        if simple.tag != "SimpleType" or enum is None or len(simple) != 1:
            raise ValueError(f"type definition {simple.get('name')!r}: only enumerations are converted")
        attrs = {"name": simple.get("name", "")}
        if enum.get("quantity") is not None:
            attrs["quantity"] = enum.get("quantity", "")
        if simple.get("description") is not None:
            attrs["description"] = simple.get("description", "")
        et = ET.SubElement(out, "EnumerationType", attrs)
        for item in enum:
            ET.SubElement(et, "Item", dict(item.attrib))
    return out


def _variable(sv: ET.Element, vr_of: Mapping[int, str]) -> ET.Element:
    typed = list(sv)
    name = sv.get("name", "")
    if len(typed) != 1 or typed[0].tag not in _TYPES:
        raise ValueError(f"variable {name!r}: one Real, Integer, Enumeration, Boolean or String "
                         "element expected")
    fmi2_type = typed[0]
    tag = _TYPES[fmi2_type.tag]
    attrs = {"name": name, "valueReference": sv.get("valueReference", "")}
    for key in ("description", "causality", "variability", "initial"):
        if sv.get(key) is not None:
            attrs[key] = sv.get(key, "")
    if tag != "Float64" and attrs.get("variability", "continuous") == "continuous":
        attrs["variability"] = "discrete"
    if fmi2_type.get("derivative") is not None:       # an index in FMI 2.0, a reference in 3.0
        attrs["derivative"] = vr_of[int(fmi2_type.get("derivative", "0"))]
    for key in _TYPE_ATTRIBUTES:
        value = fmi2_type.get(key)
        if value is not None and not (tag == "String" and key == "start"):
            attrs[key] = value
    extra = sorted(set(fmi2_type.attrib) - set(_TYPE_ATTRIBUTES) - {"derivative", "reinit"})
    if extra:
        raise ValueError(f"variable {name!r}: attributes without an FMI 3.0 conversion: {extra}")
    element = ET.Element(tag, attrs)
    if tag == "String" and fmi2_type.get("start") is not None:
        ET.SubElement(element, "Start", value=fmi2_type.get("start", ""))
    return element


def fmi3_entries(model_identifier: str, entries: Mapping[str, bytes]) -> dict[str, bytes]:
    """The archive entries of the FMI 3.0 variant of an FMI 2.0 FMU's ``entries`` (built with
    the native wrapper): its model description converted, the bridge moved to
    ``binaries/x86_64-linux/`` and the FMI 3.0 loader added there.

    Raises
    ------
    RuntimeError
        If the FMI 2.0 FMU has no bridge (built without the native wrapper) or the loader
        cannot be compiled.
    """
    from .host_support import detect_host_support
    from .native_build import FMI3_BINARIES, bridge_file_name, build_fmi3_loader

    bridge = f"binaries/linux64/{bridge_file_name(model_identifier)}"
    if bridge not in entries:
        raise RuntimeError(f"{model_identifier}: the FMI 3.0 variant needs the project's native "
                           "wrapper (the FMI 2.0 build has no bridge; MAGLEV_NATIVE_WRAPPER=0 or "
                           "no C compiler)")
    out = {name: data for name, data in entries.items() if not name.startswith("binaries/")}
    out["modelDescription.xml"] = fmi3_model_description(entries["modelDescription.xml"])
    out[f"{FMI3_BINARIES}/{bridge_file_name(model_identifier)}"] = entries[bridge]
    out[f"{FMI3_BINARIES}/{model_identifier}.so"] = build_fmi3_loader(model_identifier,
                                                                      detect_host_support())
    return out
