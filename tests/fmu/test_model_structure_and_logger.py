"""What the FMUs say about themselves to a host: ``<ModelStructure>`` and the logger's escapes.

* ``dependencies`` (FMI 2.0 section 2.2.8): every output is declared free of direct feedthrough
  at communication points (``dependencies=""``) and listed in ``<InitialUnknowns>`` with the
  knowns it depends on in Initialization Mode; checked in the XML, by ``fmpy validate`` and by
  probing the FMUs (set each input, read every output, with and without a step between).
* The logger (FMI 2.0 section 2.1.5): ``#`` is the escape character (``#r12#`` names the Real
  variable with value reference 12, ``##`` is a literal ``#``).  A message with ``#`` and
  ``#r1#`` in it, sent by the native wrapper (``bridge.c``), by the loader's helper
  (``fmi_log_escape.h``) and by the Python side (PythonFMU's binary, :class:`maglev_fmi.ModelSlave`),
  comes back verbatim from an expansion written as the FMI Library does it.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET
from zipfile import ZipFile

import numpy as np
import pytest

from orchestrator.fmu_build.native_build import NATIVE_SOURCE_DIR

TRICKY = "shaft #1 #r1# 100% ##"


def fmil_expand(message: str, real_names: dict[int, str]) -> str:
    """The FMI Library's expansion of a logged message (``fmi2_import_expand_variable_references``):
    ``##`` -> ``#``, ``#r<vr>#`` -> the name of the Real variable ``vr``; scanned left to right."""
    out, i = [], 0
    while i < len(message):
        c = message[i]
        if c != "#":
            out.append(c)
            i += 1
            continue
        if message.startswith("##", i):
            out.append("#")
            i += 2
            continue
        m = re.match(r"#r(\d+)#", message[i:])
        if m and int(m.group(1)) in real_names:
            out.append(real_names[int(m.group(1))])
            i += m.end()
            continue
        out.append(c)
        i += 1
    return "".join(out)


def test_the_expansion_is_the_fmi_librarys() -> None:
    """The test's own expansion: a reference is replaced, ``##`` is one ``#``."""
    assert fmil_expand("a #r1# b ## c", {1: "Y_mv"}) == "a Y_mv b # c"
    assert fmil_expand(TRICKY, {1: "Y_mv"}) != TRICKY       # unescaped, the message is changed


def _model_description(fmu: Path) -> ET.Element:
    with ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# ----------------------------------------------------------------------------- dependencies
def test_every_output_declares_its_dependencies(fmu_paths: dict[str, Path]) -> None:
    from fmpy.validation import validate_fmu

    for model, fmu in fmu_paths.items():
        root = _model_description(fmu)
        svs = list(root.iter("ScalarVariable"))
        index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
        outputs = [sv for sv in svs if sv.get("causality") == "output"]
        parameters = {index[sv.get("name")] for sv in svs if sv.get("causality") == "parameter"}
        inputs = {sv.get("name"): index[sv.get("name")] for sv in svs if sv.get("causality") == "input"}
        structure = root.find("ModelStructure")
        assert structure is not None and outputs, model
        declared = [(u.get("index"), u.get("dependencies")) for u in structure.findall("Outputs/Unknown")]
        assert declared == [(str(index[sv.get("name")]), "") for sv in outputs], model
        initial = {int(u.get("index", "0")): set(map(int, (u.get("dependencies") or "").split()))
                   for u in structure.findall("InitialUnknowns/Unknown")}
        assert list(initial) == [index[sv.get("name")] for sv in outputs], model
        for sv in outputs:
            assert sv.get("initial") in (None, "calculated") and all(t.get("start") is None for t in sv), model
            deps = initial[index[sv.get("name")]]
            expected = parameters | ({inputs[f"i_{c}"] for c in _COILS} if (model, sv.get("name")) ==
                                     ("ShaftPlantCurrent", "P_loss") else set())
            assert deps == expected, (model, sv.get("name"))
        assert validate_fmu(str(fmu)) == [], model


_COILS = ("x_p", "x_n", "vy_p", "vy_n", "hy_p", "hy_n", "vz_p", "vz_n", "hz_p", "hz_n")


def _probe(fmu: Path, tmp: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """Which outputs change when one input is set: in Initialization Mode, and at a
    communication point (after one step, without another)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    assert md.coSimulation is not None
    reals = [v for v in md.modelVariables if v.type == "Real"]
    inputs = [v for v in reals if v.causality == "input"]
    outputs = [v for v in reals if v.causality == "output"]
    ovr = [v.valueReference for v in outputs]
    unzip = extract(str(fmu), str(tmp / fmu.stem))
    found: tuple[dict[str, set[str]], dict[str, set[str]]] = ({}, {})
    for phase in (0, 1):
        for var in inputs:
            s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="probe")
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            if phase:
                s.exitInitializationMode()
                s.doStep(0.0, 1e-4)
            before = np.array(s.getReal(ovr))
            s.setReal([var.valueReference], [0.5 if var.unit != "V" else 5.0])
            after = np.array(s.getReal(ovr))
            changed = {o.name for o, a, b in zip(outputs, after, before, strict=True) if not a == b}
            for name in changed:
                found[phase].setdefault(name, set()).add(var.name)
            if not phase:
                s.exitInitializationMode()
            s.terminate()
            s.freeInstance()
    return found


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ShaftPlantCurrent", "ShaftPlantVoltage", "ShaftControllerCurrent"])
def test_declared_dependencies_hold(fmu_paths: dict[str, Path], tmp_path: Path, model: str) -> None:
    """No output moves when an input is set at a communication point; in Initialization Mode
    only the current plant's ``P_loss`` does, with its coil currents (as declared)."""
    init, step = _probe(fmu_paths[model], tmp_path)
    assert step == {}, step
    expected = {"P_loss": {f"i_{c}" for c in _COILS}} if model == "ShaftPlantCurrent" else {}
    assert init == expected


# ----------------------------------------------------------------------------- logger
def _raw_logger() -> tuple[Any, list[str]]:
    from fmu_helpers import proxied_callbacks

    messages: list[str] = []

    def logger(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        messages.append(message.decode())

    return proxied_callbacks(logger), messages   # FMPy's proxy target is process-wide


def test_native_wrapper_escapes_hash_in_messages(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """A refused call logs the instance name (the slave's message, sent by ``bridge.c``); named
    ``TRICKY``, it survives the expansion."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    fmu = fmu_paths["ShaftPlantCurrent"]
    md = read_model_description(str(fmu))
    assert md.coSimulation is not None
    names = {v.valueReference: v.name for v in md.modelVariables if v.type == "Real"}
    assert 1 in names
    cb, messages = _raw_logger()
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(tmp_path / "u")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=TRICKY)
    s.instantiate(callbacks=cb, loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    y_mv = next(v.valueReference for v in md.modelVariables if v.name == "Y_mv")
    with pytest.raises(FMICallException):       # an output cannot be set: fmi2Error, logged by the slave
        s.setReal([y_mv], [0.0])
    s.terminate()
    s.freeInstance()
    refused = [m for m in messages if "Y_mv" in m]
    assert refused, messages
    assert all(f"'{TRICKY}'" in fmil_expand(m, names) for m in refused), refused


def test_loader_helper_escapes_hash_and_percent(tmp_path: Path) -> None:
    """``fmi_log_escape`` (used by ``loader.c``'s messages before the bridge and by ``bridge.c``):
    ``#`` and ``%`` doubled, and a message cut to the buffer never ends in half an escape."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    src = tmp_path / "t.c"
    src.write_text('#include <stdio.h>\n#include "fmi_log_escape.h"\n'
                   'int main(int argc, char **argv) { char out[4096], small[6];\n'
                   '  fmi_log_escape(argv[1], out, sizeof out); fmi_log_escape(argv[1], small, sizeof small);\n'
                   '  printf("%s\\n%s\\n%zu\\n", out, small, fmi_log_escaped_size(argv[1])); return 0; }\n')
    exe = tmp_path / "t"
    subprocess.run([cc, "-Wall", "-Werror", f"-I{NATIVE_SOURCE_DIR}", "-o", str(exe), str(src)], check=True)
    out, small, size = subprocess.run([str(exe), TRICKY], capture_output=True, text=True,
                                      check=True).stdout.splitlines()
    assert out == TRICKY.replace("%", "%%").replace("#", "##") and int(size) == len(out) + 1
    assert fmil_expand(out.replace("%%", "%"), {1: "Y_mv"}) == TRICKY     # the host's printf, then FMIL
    assert small == "shaft"                     # 6 bytes: "shaft" and its terminator


def test_python_side_escapes_hash_for_pythonfmus_binary() -> None:
    """Behind PythonFMU's binary (no ``fmi_error_status``) the slave escapes its messages itself;
    behind our wrapper it leaves them to ``bridge.c`` (no double escape)."""
    from maglev_plant.shaft_plant_current import ShaftPlantCurrent

    for wrapper, expected in ((False, TRICKY.replace("#", "##")), (True, TRICKY)):
        slave = ShaftPlantCurrent(instance_name="probe", fmi_error_status=wrapper)
        slave.log(TRICKY)
        assert slave.log_queue[-1].msg == expected
    assert fmil_expand(TRICKY.replace("#", "##"), {1: "Y_mv"}) == TRICKY


def test_our_master_shows_messages_expanded() -> None:
    """The master's log sink shows ``##`` as ``#`` (FMI 2.0 section 2.1.5), references unresolved."""
    from orchestrator.fmi_access import LogSink, expand_fmi_log

    assert expand_fmi_log("a ## b #r1# c", {("r", 1): "Y_mv"}) == "a # b Y_mv c"
    sink = LogSink("x")
    sink(3, "logStatusError", "shaft ##1 #r1#")
    assert sink.error_text() == "shaft #1 #r1#"
