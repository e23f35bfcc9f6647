"""The FMI 3.0 co-simulation variants (``orchestrate build --fmi3``) against their FMI 2.0 twins.

Each variant must (a) be a valid FMI 3.0 FMU (``fmpy validate``: schema and structure), (b)
declare what its twin declares (read back by FMPy's model-description reader, not by our
build), (c) give its twin's outputs to 1e-12 relative in FMPy's ``simulate_fmu``, (d) behave
as FMI 3.0 says through ``FMU3Slave`` (types, state machine, ``fmi3DoStep``'s output arguments,
FMU states, refused calls with a message naming the FMI 3.0 function),
and (e) run the closed loop fig2-mean through our master exactly as the FMI 2.0 pair does.
"""
from __future__ import annotations

import ctypes
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

MODELS = ("ShaftPlantCurrent", "ShaftControllerCurrent", "ShaftPlantVoltage",
          "ShaftControllerVoltage", "ShaftControllerPID")
#: FMI 2.0 type -> FMI 3.0 type (fmpy's names)
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration",
             "Boolean": "Boolean", "String": "String"}


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The five FMI 3.0 variants, built once for this module from this checkout."""
    from orchestrator.fmu_build.build import build_fmus

    out = tmp_path_factory.mktemp("fmu3")
    build_fmus(out, fmi3=True)
    return out


def _slots(obj: Any) -> dict[str, Any]:
    """The attributes of one of FMPy's model-description objects (they use ``__slots__``)."""
    return {k: getattr(obj, k) for cls in type(obj).__mro__ for k in getattr(cls, "__slots__", ())
            if k != "__weakref__"}


# ------------------------------------------------------------------ the model descriptions
@pytest.mark.parametrize("name", MODELS)
def test_fmpy_validates_the_fmi3_variant(fmi3_dir: Path, name: str) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmi3_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", MODELS)
def test_fmi3_model_description_declares_what_the_twin_declares(
        fmi3_dir: Path, fmu_paths: dict[str, Path], name: str) -> None:
    from fmpy import read_model_description

    md2: Any = read_model_description(str(fmu_paths[name]))
    md3: Any = read_model_description(str(fmi3_dir / f"{name}.fmu"))
    cs2, cs3 = md2.coSimulation, md3.coSimulation
    assert md3.fmiVersion == "3.0" and md2.fmiVersion == "2.0"
    assert md3.guid == md2.guid                     # instantiationToken = the twin's GUID
    assert cs3.modelIdentifier == cs2.modelIdentifier == name
    assert cs3.canGetAndSetFMUstate and cs3.canSerializeFMUstate == cs2.canSerializeFMUstate
    assert not cs3.hasEventMode and not cs3.needsExecutionTool
    assert cs3.canHandleVariableCommunicationStepSize
    assert [u.name for u in md3.unitDefinitions] == [u.name for u in md2.unitDefinitions]
    for u2, u3 in zip(md2.unitDefinitions, md3.unitDefinitions, strict=True):
        assert _slots(u3.baseUnit) == _slots(u2.baseUnit), u2.name
    by_name = {v.name: v for v in md3.modelVariables}
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert (time.name, time.type, time.unit) == ("time", "Float64", "s")
    assert time.valueReference not in {v.valueReference for v in md2.modelVariables}
    assert set(by_name) == {v.name for v in md2.modelVariables} | {"time"}
    for v2 in md2.modelVariables:
        v3: Any = by_name[v2.name]
        assert v3.type == FMI3_TYPE[v2.type], v2.name
        assert v3.valueReference == v2.valueReference, v2.name
        assert v3.causality == v2.causality and v3.initial == v2.initial, v2.name
        expected = v2.variability
        if v2.type != "Real" and expected == "continuous":
            expected = "discrete"                   # FMI 3.0: continuous only for floats
        assert v3.variability == expected, v2.name
        assert (v3.unit, v3.min, v3.max, v3.description) == (v2.unit, v2.min, v2.max, v2.description), v2.name
        if v2.type == "Enumeration":
            assert v3.declaredType.name == v2.declaredType.name, v2.name
            assert [(i.name, i.value) for i in v3.declaredType.items] == \
                   [(i.name, i.value) for i in v2.declaredType.items], v2.name
        start2 = v2.start
        if v2.type == "Boolean" and start2 is not None:
            start2 = start2 in ("true", "1", True)
            assert (v3.start in ("true", "1", True)) == start2, v2.name
        else:
            assert v3.start == start2, v2.name

    def structure(unknowns: Any) -> list[tuple[str, list[str] | None]]:
        return [(u.variable.name, None if u.dependencies is None else sorted(d.name for d in u.dependencies))
                for u in unknowns]

    assert structure(md3.outputs) == structure(md2.outputs) and md2.outputs
    assert all(deps == [] for _, deps in structure(md3.outputs))
    assert structure(md3.initialUnknowns) == structure(md2.initialUnknowns) and md2.initialUnknowns
    # the tool annotation (what the master checks): FMI 2.0 <VendorAnnotations><Tool>, FMI 3.0
    # <Annotations><Annotation>, read back alike
    from orchestrator.fmu_interface import read_interface

    declared = read_interface(fmu_paths[name]).declared
    assert read_interface(fmi3_dir / f"{name}.fmu").declared == declared
    assert declared["modelFingerprint"] == "model_sha256" and ("samplingPeriod" in declared) == ("Controller" in name)


# ------------------------------------------------------------------ FMPy's simulate_fmu
@pytest.mark.parametrize("name", MODELS)
def test_simulate_fmu_gives_the_twins_outputs(fmi3_dir: Path, fmu_paths: dict[str, Path],
                                              name: str) -> None:
    from fmpy import simulate_fmu

    kwargs: dict[str, Any] = dict(stop_time=0.02, step_size=1e-4, output_interval=1e-4)
    r2 = simulate_fmu(str(fmu_paths[name]), **kwargs)
    r3 = simulate_fmu(str(fmi3_dir / f"{name}.fmu"), **kwargs)
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 201
    moving = 0
    for column in r2.dtype.names or ():
        a, b = np.asarray(r2[column], float), np.asarray(r3[column], float)
        assert np.all(np.abs(b - a) <= 1e-12 * np.abs(a)), column
        moving += int(np.ptp(a) > 0)
    assert moving > 2          # the comparison covers outputs that change, not constants only


# ------------------------------------------------------------------ FMU3Slave, call by call
class _Log:
    def __init__(self) -> None:
        self.messages: list[tuple[int, str]] = []

    def __call__(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def errors_since(self, n: int) -> str:
        return "\n".join(m for s, m in self.messages[n:] if s >= 3)


def _slave(path: Path, tmp_path: Path) -> tuple[Any, Any]:
    """The model description and an ``FMU3Slave`` (not instantiated) of the FMU at ``path``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md: Any = read_model_description(str(path))
    return md, FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "x")),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=path.stem)


def _vr(md: Any, name: str) -> int:
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def test_fmu3slave_types_state_machine_step_and_fmu_states(fmi3_dir: Path, tmp_path: Path) -> None:
    from fmpy.fmi1 import FMICallException

    md, fmu = _slave(fmi3_dir / "ShaftControllerCurrent.fmu", tmp_path)
    log = _Log()
    fmu.instantiate(loggingOn=True, logMessage=log)
    enum, integer = _vr(md, "discretization"), _vr(md, "nu_reading")
    boolean, string, real = _vr(md, "beta_feedback"), _vr(md, "trajectory"), _vr(md, "Ta")
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]

    def refused(call: Any, *words: str) -> str:
        n = len(log.messages)
        with pytest.raises(FMICallException) as info:
            call()
        assert info.value.status == 3                           # fmi3Error, never fatal
        text = log.errors_since(n)
        for word in words:
            assert word in text, (word, text)
        assert not re.search(r"fmi2[A-Z]", text), text          # FMI 3.0 function names only
        return text

    refused(lambda: fmu.doStep(0.0, 1e-3), "fmi3DoStep", "not allowed in state Instantiated")
    refused(lambda: fmu.getFloat64([real]), "fmi3GetFloat64", "Instantiated")
    # every type in Instantiated: parameters may be set
    fmu.setInt64([enum], [1])
    fmu.setInt32([integer], [1])
    fmu.setBoolean([boolean], [False])
    start = next(v.start for v in md.modelVariables if v.name == "trajectory")
    fmu.setString([string], [start])
    refused(lambda: fmu.setInt32([enum], [0]), "fmi3SetInt32", "is an Enumeration", "fmi3Get/SetInt64")
    refused(lambda: fmu.setInt64([integer], [0]), "fmi3SetInt64", "not an Enumeration")
    refused(lambda: fmu.setInt64([enum], [7]), "fmi3SetInt64")           # declared range 0..1
    refused(lambda: fmu.setFloat64([enum], [1.0]), "fmi3SetFloat64")     # wrong type
    fmu.enterInitializationMode(startTime=0.0, stopTime=0.01)
    assert fmu.getInt64([enum]) == [1] and fmu.getInt32([integer]) == [1]
    assert fmu.getBoolean([boolean]) == [False]
    assert fmu.getString([string]) == [start]
    assert fmu.getFloat64([real]) == [1e-3]
    time_vr = _vr(md, "time")                       # the independent variable: the current time
    assert fmu.getFloat64([time_vr, real]) == [0.0, 1e-3]
    refused(lambda: fmu.getInt32([enum]), "fmi3GetInt32", "is an Enumeration")
    refused(lambda: fmu.getFloat32([real]), "fmi3GetFloat32", "no variable of this type")
    buf = (ctypes.c_double * 2)()
    vrs = (ctypes.c_uint32 * 1)(real)
    refused(lambda: fmu.fmi3GetFloat64(fmu.component, vrs, 1, buf, 2), "nValues = 2")
    refused(lambda: fmu.doStep(0.0, 1e-3), "fmi3DoStep", "InitializationMode")
    fmu.exitInitializationMode()

    h = 1e-3
    assert fmu.doStep(0.0, h) == (False, False, False, h)
    assert fmu.getFloat64([real, time_vr]) == [1e-3, h]
    refused(lambda: fmu.doStep(0.5, h), "fmi3DoStep", "not the end of the previous step")
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    fmu.setFloat64(inputs, [2e-5] * len(inputs))            # measurements off the centre
    state = fmu.getFMUState()
    run_a = []
    for k in range(1, 5):
        event, terminate, early, last = fmu.doStep(k * h, h)
        assert (event, terminate, early) == (False, False, False) and last == k * h + h
        run_a.append(fmu.getFloat64(outputs))
    assert any(a != run_a[0] for a in run_a[1:])                # the outputs move
    fmu.setFMUState(state)
    run_b = [fmu.doStep(k * h, h) and fmu.getFloat64(outputs) for k in range(1, 5)]
    assert run_b == run_a
    # canSerializeFMUState="false", as the twin declares (the slave's state holds objects its
    # _fmu_state_to_bytes cannot encode): refused with fmi3Error and the reason, nothing lost
    refused(lambda: fmu.serializeFMUState(state), "fmi3SerializedFMUStateSize", "not JSON serializable")
    fmu.setFMUState(state)
    assert [fmu.doStep(k * h, h) and fmu.getFloat64(outputs) for k in range(1, 5)] == run_a
    fmu.freeFMUState(state)
    refused(lambda: fmu.enterEventMode(), "fmi3EnterEventMode")
    fmu.terminate()
    refused(lambda: fmu.doStep(5 * h, h), "fmi3DoStep", "Terminated")
    assert fmu.getInt64([enum]) == [1]                          # getters after fmi3Terminate
    fmu.reset()                                                 # back to Instantiated, defaults
    refused(lambda: fmu.getFloat64([real]), "fmi3GetFloat64", "Instantiated")
    fmu.enterInitializationMode(startTime=0.0)
    assert fmu.getInt64([enum]) == [0]
    fmu.exitInitializationMode()
    fmu.terminate()
    fmu.freeInstance()


def test_event_mode_is_refused_at_instantiation(fmi3_dir: Path, tmp_path: Path) -> None:
    _md, fmu = _slave(fmi3_dir / "ShaftPlantCurrent.fmu", tmp_path)
    log = _Log()
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(loggingOn=True, eventModeUsed=True, logMessage=log)
    assert "fmi3InstantiateCoSimulation: eventModeUsed is true" in log.errors_since(0)
    # another build's token is refused too (the GUID check of FMI 2.0)
    fmu.guid = "{00000000-0000-0000-0000-000000000000}"
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(loggingOn=True, logMessage=log)
    assert "instantiationToken {00000000" in log.errors_since(0)


# ------------------------------------------------------------------ the closed loop, our master
def test_closed_loop_fig2_mean_fmi3_pair_equals_fmi2_pair(fmi3_dir: Path, fmu_dir: Path,
                                                          tmp_path: Path) -> None:
    rows = {}
    for label, folder in (("fmi2", fmu_dir), ("fmi3", fmi3_dir)):
        out = tmp_path / label
        done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "fig2-mean",
                               "--fmu-dir", str(folder), "--out", str(out),
                               "--set", "scenario.stop_time=0.03"],
                              capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr[-3000:]
        run = out / "fig2-mean"
        provenance = json.loads((run / "fig2-mean.provenance.json").read_text())
        for role in ("plant", "controller"):
            used = Path(provenance["fmus"][role]["path"])
            assert used.parent == folder.resolve(), used
        rows[label] = (run / "fig2-mean.csv").read_bytes()
    header = rows["fmi2"].splitlines()[0].decode()
    assert "plant.Y" in header.split(",") and len(rows["fmi2"].splitlines()) == 302
    a = np.genfromtxt(rows["fmi2"].splitlines(), delimiter=",", names=True)
    b = np.genfromtxt(rows["fmi3"].splitlines(), delimiter=",", names=True)
    for column in a.dtype.names or ():
        assert np.all(np.abs(b[column] - a[column]) <= 1e-12 * np.abs(a[column])), column
    assert np.ptp(a["plantY"]) > 1e-4               # the transitions ran (genfromtxt drops the dot)
    assert rows["fmi3"] == rows["fmi2"]             # in fact bit for bit


# ------------------------------------------------------------------ orchestrate check's host
def test_stdlib_host_runs_the_fmi3_variant_as_the_twin(fmi3_dir: Path, fmu_paths: dict[str, Path],
                                                       tmp_path: Path) -> None:
    """``orchestrator/stdlib_host.py`` (the host of ``orchestrate check``) takes an FMI 3.0 FMU
    through fmi3 calls: 20 steps of the current plant with a start value, as its twin gives them."""
    import zipfile

    from fmpy import read_model_description

    from orchestrator import stdlib_host

    rows = {}
    for label, path in (("fmi2", fmu_paths["ShaftPlantCurrent"]), ("fmi3", fmi3_dir / "ShaftPlantCurrent.fmu")):
        md: Any = read_model_description(str(path))
        unzip = tmp_path / label
        with zipfile.ZipFile(path) as z:
            z.extractall(unzip)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        plan = tmp_path / f"{label}.txt"
        plan.write_text(f"fmu p {unzip} {md.coSimulation.modelIdentifier} {md.guid}\n"
                        f"real p {vr['Y_0']} -1e-4\nrecord p {vr['Y']}\nrecord p {vr['Y_mv']}\n"
                        "run 20 0.0001\n")
        done = subprocess.run([sys.executable, stdlib_host.__file__, str(plan)], capture_output=True,
                              text=True, check=False)
        assert done.returncode == 0, done.stderr[-2000:]
        rows[label] = done.stdout.splitlines()
    assert len(rows["fmi2"]) == 21 and rows["fmi3"] == rows["fmi2"]
    assert len({line.split(",")[1] for line in rows["fmi2"]}) > 2          # Y moves (it falls)
