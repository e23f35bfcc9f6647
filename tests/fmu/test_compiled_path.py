"""The compiled step path of the native wrapper (docs/native_wrapper.md), where users meet it.

Every case runs one FMPy script in two fresh processes, once as the FMU starts by default
(its compiled path) and once with ``MAGLEV_FMI_COMPILED=0`` (every call in Python), and
compares what the host sees: every output at every step (bit for bit, NaN equal to NaN), the
status of every call and every log line but the one that names the path.  The script uses
what a master uses between steps (``fmi2SetReal`` of inputs, ``fmi2DoStep``, ``fmi2GetReal`` of
outputs) and what must leave the compiled path and come back: tunable parameters
(``fmi2SetInteger``), a failed sensor (NaN), an FMU state taken and restored and the steps
replayed, refused calls (a fixed parameter, an unknown value reference, a step size the FMU
refuses, a non-finite input that must be finite), ``fmi2Terminate`` and the getters after it.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

#: the script of one run (argv: FMU, output file); prints nothing but errors
SCRIPT = r'''
import json, math, sys
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

fmu, out = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
by_name = {v.name: v.valueReference for v in md.modelVariables}
outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
log, calls = [], []

def logger(env, name, status, category, message):
    log.append([status, message.decode()])

cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(logger)
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="x")
s.instantiate(callbacks=cb, loggingOn=True)

def call(what, f, *args):
    try:
        r = f(*args)
        calls.append([what, 0])
        return r
    except FMICallException as exc:
        calls.append([what, exc.status])
        return None

controller = md.modelName.startswith("ShaftController")
voltage = "Voltage" in md.modelName
Ta = 0.5e-3 if voltage else 1e-3
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
if controller:
    s.setInteger([by_name["trajectory_preset"]], [2])            # fig3: orbit and spin
    s.setReal([by_name["Ta"]], [Ta])
s.exitInitializationMode()
if controller:
    inputs = [by_name[n] for n in ("X", "Y_mv", "Y_mh", "Z_mv", "Z_mh", "omega", "phi")]
    if voltage:
        inputs += [v.valueReference for v in md.modelVariables if v.causality == "input" and v.name.startswith("i_")]
else:
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.name[:2] in ("i_", "u_")]
n = 4                                                  # communication steps per sample
h = Ta / n

def values(k):
    t = k * h
    if controller:
        v = [2e-5 * math.sin(37 * t + i) for i in range(5)] + [300.0, (300.0 * t) % (2 * math.pi)]
        if 40 <= k < 48:
            v[1] = math.nan                             # a failed sensor
        if voltage:
            v += [1.5 + 0.2 * math.sin(50 * t + c) for c in range(10)]
        return v
    if voltage:
        return [4.0 * math.sin(40 * t + c) + (2.0 if c in (2, 6) else 0.0) for c in range(10)]
    return [2.2 + (0.3 if c % 2 == 0 else -0.3) * math.sin(40 * t + c) for c in range(10)]

rows = []
tunable = by_name["discretization" if controller else "sensor_dropout"]

def step(k):
    if k == 20:
        call("setInteger tunable", s.setInteger, [tunable], [1])
    if k == 30:
        call("setReal fixed", s.setReal, [by_name["Ta" if controller else "m"]], [1.0])      # refused
        call("getReal unknown", s.getReal, [999999])                                       # refused
    if k == 70:
        call("setInteger tunable back", s.setInteger, [tunable], [0])
    call("setReal", s.setReal, inputs, values(k))
    call("doStep", s.doStep, k * h, h)
    rows.append(list(call("getReal", s.getReal, outputs) or []))

for k in range(120):
    if k == 60:
        state = call("getFMUstate", s.getFMUstate)
        replay_from = len(rows)
    step(k)
replayed = len(rows)
call("setFMUstate", s.setFMUstate, state)
for k in range(60, 120):
    step(k)
call("freeFMUstate", s.freeFMUstate, state)
call("doStep bad size", s.doStep, 120 * h, 0.3 * h if controller else 1.0)       # refused: the Error state
call("reset", s.reset)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
if controller:
    s.setInteger([by_name["trajectory_preset"]], [2])
    s.setReal([by_name["Ta"]], [Ta])
s.exitInitializationMode()
for k in range(10):
    step(k)
if controller:                                       # a non-finite excitation: refused (fmi2Discard)
    call("setReal exc", s.setReal, [by_name["exc_vy"]], [math.nan])
    call("doStep nan", s.doStep, 10 * h, h)
    rows.append(list(call("getReal after", s.getReal, outputs) or []))
else:
    call("terminate", s.terminate)
    rows.append(list(call("getReal terminated", s.getReal, outputs) or []))
    call("setReal terminated", s.setReal, inputs[:1], [1.0])                                # refused
s.freeInstance()
json.dump({"rows": rows, "calls": calls, "log": log, "replay": [replay_from, replayed]}, open(out, "w"))
'''

FMUS = ("ShaftPlantCurrent", "ShaftPlantVoltage", "ShaftControllerCurrent", "ShaftControllerVoltage")


def _run(fmu: Path, out: Path, compiled: bool) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k != "MAGLEV_FMI_COMPILED"}
    if not compiled:
        env["MAGLEV_FMI_COMPILED"] = "0"
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(fmu), str(out)], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


def _path_lines(log: list[list[Any]]) -> list[str]:
    return [m for _, m in log if "takes the Python path" in m or "take the compiled path" in m]


@pytest.fixture(scope="module", params=FMUS)
def both_paths(request: pytest.FixtureRequest, fmu_paths: dict[str, Path],
               tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, Any], dict[str, Any]]:
    name = request.param
    tmp = tmp_path_factory.mktemp(f"compiled_{name}")
    return name, _run(fmu_paths[name], tmp / "fast.json", True), _run(fmu_paths[name], tmp / "python.json", False)


def test_each_run_names_the_path_its_steps_take(both_paths: tuple[str, dict[str, Any], dict[str, Any]]) -> None:
    _, fast, python = both_paths
    # once per instance: instantiated, then reset
    assert len(_path_lines(fast["log"])) == 2 and all("take the compiled path" in m for m in _path_lines(fast["log"]))
    # the wrapper says it once per instance, and the slave is not asked
    assert _path_lines(python["log"]) == ["MAGLEV_FMI_COMPILED=0: every fmi2DoStep takes the Python path"]


def test_outputs_are_bit_identical_to_the_python_path(both_paths: tuple[str, dict[str, Any], dict[str, Any]]
                                                      ) -> None:
    name, fast, python = both_paths
    a, b = np.array(fast["rows"], dtype=float), np.array(python["rows"], dtype=float)
    assert a.shape == b.shape and a.shape[0] == 191, name
    assert np.array_equal(a, b, equal_nan=True), f"{name}: first difference at row {np.argwhere(a != b)[0]}"
    assert np.isfinite(a[:120]).mean() > 0.95            # a run with values, not a run of NaN
    assert np.nanmax(np.ptp(a[:120], axis=0)) > 0.0      # the outputs move


def test_statuses_and_log_lines_are_those_of_the_python_path(
        both_paths: tuple[str, dict[str, Any], dict[str, Any]]) -> None:
    name, fast, python = both_paths
    assert fast["calls"] == python["calls"]
    refused = {what for what, status in fast["calls"] if status != 0}
    expected = {"setReal fixed", "getReal unknown", "doStep bad size"}
    expected |= {"doStep nan"} if name.startswith("ShaftController") else {"setReal terminated"}
    assert refused == expected, name
    strip = set(_path_lines(fast["log"])) | {m for _, m in python["log"] if "MAGLEV_FMI_COMPILED" in m}

    def lines(log: list[list[Any]]) -> list[tuple[int, str]]:     # the message; tracebacks name temp folders
        return [(status, m.splitlines()[0]) for status, m in log if m not in strip]
    assert lines(fast["log"]) == lines(python["log"])
    assert sum(status != 0 for status, _ in lines(fast["log"])) >= 4      # the refusals said why


def test_a_restored_state_replays_the_same_steps(both_paths: tuple[str, dict[str, Any], dict[str, Any]]) -> None:
    name, fast, _ = both_paths
    start, end = fast["replay"]
    rows = np.array(fast["rows"], dtype=float)
    first, again = rows[start:end], rows[end:end + (end - start)]
    assert np.array_equal(first, again, equal_nan=True), name


def test_the_pid_baseline_says_that_it_steps_in_python(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    run = _run(fmu_paths["ShaftControllerPID"], tmp_path / "pid.json", True)
    assert {m.split(": ", 1)[1] for m in _path_lines(run["log"])} == {
        "fmi2DoStep takes the Python path: the PID baseline's sample runs in Python"}
