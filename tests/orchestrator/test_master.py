"""Tests of the co-simulation master, scenario files, recorder and the ``run``/``list`` CLI.

Uses the project's plant FMU (session fixture ``fmu_dir`` of conftest.py) and two tiny test
FMUs built here with PythonFMU:

* ``MtSource``: output ``F_dist_y = amplitude + offset`` (same name as a plant input, so it
  connects by name), ``last_t`` (the ``currentCommunicationPoint`` of the last ``doStep``),
  ``n_done`` (Integer, steps done); tunable parameter ``amplitude``, input ``offset``,
  parameter ``Ta``; refuses every step at ``t >= fail_time`` (``doStep`` -> fmi2Discard).
* ``MtForeign``: declares a String local constant ``model_sha256 = "different"``.
"""
from __future__ import annotations

import csv
import logging
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io

from orchestrator import cli
from orchestrator.errors import FmuCallError, MasterError, ScenarioError
from orchestrator.master import RunResult, run_scenario
from orchestrator.recorder import matlab_names, read_csv
from orchestrator.scenario import load_scenario, read_interface, scenario_from_dict

G = 9.81
MASS = 6.0
H = 1e-3
CLEARANCE = 0.25e-3
HOVER_FORCE = MASS * G

_SOURCE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class MtSource(Fmi2Slave):
    """Test source for the master tests."""

    author = "tests"
    description = "F_dist_y = amplitude + offset, refuses steps at t >= fail_time"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.amplitude = 0.0
        self.fail_time = 1.0e300
        self.Ta = 1.0e-3
        self.offset = 0.0
        self.F_dist_y = 0.0
        self.last_t = -1.0
        self.n_done = 0
        self.register_variable(Real("amplitude", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("Ta", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("offset", causality=Fmi2Causality.input))
        self.register_variable(Real("F_dist_y", causality=Fmi2Causality.output))
        self.register_variable(Real("last_t", causality=Fmi2Causality.output))
        self.register_variable(Integer("n_done", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.F_dist_y = self.amplitude + self.offset

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time:
            self.log(f"MtSource refuses the step at t = {current_time!r}", Fmi2Status.error)
            return False
        self.last_t = current_time
        self.n_done += 1
        self.F_dist_y = self.amplitude + self.offset
        return True
'''

_FOREIGN = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class MtForeign(Fmi2Slave):
    """Test FMU bundling a 'different model'."""

    author = "tests"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model_sha256 = "different"
        self.dummy = 0.0
        self.register_variable(String("model_sha256", causality=Fmi2Causality.local,
                                      variability=Fmi2Variability.constant,
                                      initial=Fmi2Initial.exact))
        self.register_variable(Real("dummy", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def _annotate(fmu: Path, attributes: dict[str, str]) -> None:
    """Give a PythonFMU-built FMU the tool annotation that declares what the master checks
    (``<VendorAnnotations><Tool name="maglev-shaft-fmi"><Interface .../>``), as a vendor would."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    vendor = ET.Element("VendorAnnotations")
    ET.SubElement(ET.SubElement(vendor, "Tool", name="maglev-shaft-fmi"), "Interface", attributes)
    root.insert(next(i for i, c in enumerate(root) if c.tag == "ModelVariables"), vendor)
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)


def _build_test_fmu(name: str, source: str, dest: Path, declared: dict[str, str] | None = None) -> Path:
    from pythonfmu.builder import FmuBuilder

    src_dir = dest / f"src_{name}"
    src_dir.mkdir()
    script = src_dir / f"{name.lower()}_fmu.py"
    script.write_text(textwrap.dedent(source))
    saved = list(sys.path)
    try:
        fmu = Path(FmuBuilder.build_FMU(script, dest=dest, project_files=[]))
    finally:
        sys.path[:] = saved
        sys.modules.pop(script.stem, None)
    if declared:
        _annotate(fmu, declared)
    return fmu


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``{"source": MtSource.fmu, "foreign": MtForeign.fmu, "undeclared": MtUndeclared.fmu}``;
    the first two declare their sampling period ``Ta`` and model fingerprint, the third is
    MtSource without the declaration."""
    out = tmp_path_factory.mktemp("test_fmus")
    return {"source": _build_test_fmu("MtSource", _SOURCE, out, {"samplingPeriod": "Ta"}),
            "foreign": _build_test_fmu("MtForeign", _FOREIGN, out, {"modelFingerprint": "model_sha256"}),
            "undeclared": _build_test_fmu("MtUndeclared", _SOURCE.replace("MtSource", "MtUndeclared"), out)}


@pytest.fixture(scope="module")
def plant_drop(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    """The built-in plant-drop scenario, run once into a temporary results folder."""
    calls: list[tuple[int, int]] = []
    scenario = load_scenario("plant-drop", fmu_dir)
    result = run_scenario(scenario, tmp_path_factory.mktemp("results"),
                          progress=lambda k, n: calls.append((k, n)))
    result.progress_calls = calls  # type: ignore[attr-defined]
    return result


def _plant_and_source(test_fmus: dict[str, Path], *, stop_time: float = 0.025,
                      amplitude: float = HOVER_FORCE, **extra: Any) -> dict[str, Any]:
    raw: dict[str, Any] = {
        "scenario": {"name": "pair", "stop_time": stop_time, "step_size": H},
        "fmus": {
            "plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"]},
            "source": {"fmu": str(test_fmus["source"]), "unconnected": ["offset"],
                       "parameters": {"amplitude": amplitude}},
        },
        "record": {"variables": ["plant.Y", "plant.F_dist_y", "source.F_dist_y",
                                 "source.last_t", "source.n_done"]},
    }
    raw.update(extra)
    return raw


# ----------------------------------------------------------------------------- plant-drop
def test_plant_drop_free_fall_then_touchdown(plant_drop: RunResult) -> None:
    r = plant_drop
    assert r.completed and r.scenario == "plant-drop"
    assert r.n_steps == 100 and r.reached_time == pytest.approx(0.1, rel=0, abs=1e-15)
    t, y = r.data["time"], r.data["plant.Y"]
    free = np.abs(G * t ** 2 / 2) < 0.9 * CLEARANCE  # before touchdown (about 7 ms)
    assert free.sum() == 7
    np.testing.assert_allclose(y[free], -G * t[free] ** 2 / 2, rtol=1e-9, atol=1e-16)
    assert np.all(r.data["plant.touchdown"][free] == 0.0)
    assert r.data["plant.touchdown"][-1] == 1.0
    assert -CLEARANCE - 30e-6 < y[-1] < -CLEARANCE + 5e-6  # resting on the backup bearing
    assert r.progress_calls[0] == (0, 100) and r.progress_calls[-1] == (100, 100)  # type: ignore[attr-defined]
    # after every step, or after every chunk of the C loop (orchestrator.native_loop): increasing
    steps = [k for k, _ in r.progress_calls]  # type: ignore[attr-defined]
    assert steps == sorted(set(steps)) and all(n == 100 for _, n in r.progress_calls)  # type: ignore[attr-defined]


def test_time_grid_is_k_times_h_exactly(plant_drop: RunResult) -> None:
    expected = [k * H for k in range(101)]
    assert plant_drop.data["time"].tolist() == expected
    assert read_csv(plant_drop.csv_path)["time"].tolist() == expected  # type: ignore[arg-type]


def test_csv_columns_rows_and_mat_file(plant_drop: RunResult, fmu_dir: Path) -> None:
    outputs = [v.name for v in read_interface(fmu_dir / "ShaftPlantCurrent.fmu").outputs]
    assert plant_drop.csv_path is not None and plant_drop.mat_path is not None
    assert plant_drop.csv_path.name == "plant-drop.csv"
    assert plant_drop.csv_path.parent.name == "plant-drop"
    with plant_drop.csv_path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    assert header == ["time"] + [f"plant.{n}" for n in outputs]
    assert len(rows) == 1 + 101
    # every value is written with repr precision and equals the in-memory data
    for j, name in enumerate(header):
        col = plant_drop.data[name]
        assert [r[j] for r in rows[1:]] == [repr(float(v)) for v in col]
    mat = scipy.io.loadmat(str(plant_drop.mat_path))
    names = matlab_names(header)
    assert names[0] == "time" and "plant_Y" in names
    for name, mname in zip(header, names, strict=True):
        np.testing.assert_array_equal(mat[mname].ravel(), plant_drop.data[name])


def test_matlab_names_are_safe_and_unique() -> None:
    assert matlab_names(["time", "plant.Y", "plant_Y", "1x.a[2]"]) == \
        ["time", "plant_Y", "plant_Y_2", "v_1x_a_2_"]


def test_recorder_allocates_as_it_grows(tmp_path: Path) -> None:
    """A recording announced as 2e8 rows (stop_time = 1e4 s at 50 us) allocates one chunk, not
    the 26 GiB of the whole run; rows across chunk boundaries read back in order."""
    from orchestrator.recorder import Recorder

    columns = [f"c{j}" for j in range(16)]
    rec = Recorder(columns, capacity=200_000_001)
    assert rec.allocated_bytes <= Recorder.CHUNK_ROWS * 17 * 8
    rec.close()

    class Small(Recorder):
        CHUNK_ROWS = 8

    rec = Small(["a", "b"], tmp_path / "r.csv", tmp_path / "r.mat", capacity=10 ** 12)
    first = rec.allocated_bytes
    for k in range(50):
        rec.record(k * 0.5, [k, -k])
    assert rec.allocated_bytes <= first + 7 * 8 * 3 * 8      # ceil(50 / 8) chunks
    rec.close()
    data = rec.as_dict()
    assert data["a"].tolist() == list(range(50)) and data["time"][-1] == 24.5
    mat = scipy.io.loadmat(str(tmp_path / "r.mat"))
    assert mat["b"].ravel().tolist() == [-k for k in range(50)]
    assert read_csv(tmp_path / "r.csv")["a"].tolist() == list(range(50))


# ----------------------------------------------------------------------------- connections, events
def test_two_instances_of_one_fmu_are_independent(fmu_dir: Path) -> None:
    raw = {"scenario": {"name": "two", "stop_time": 0.005, "step_size": H},
           "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"]},
                    "plant2": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"], "parameters": {"Y_0": -1e-4}}},
           "record": {"variables": ["plant.Y", "plant2.Y"]}}
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert sc.connections == ()  # plant inputs and outputs share no name
    for _ in range(2):  # and again in the same process
        r = run_scenario(sc)
        t = r.data["time"]
        np.testing.assert_allclose(r.data["plant.Y"], -G * t ** 2 / 2, rtol=1e-9, atol=1e-16)
        np.testing.assert_allclose(r.data["plant2.Y"], -1e-4 - G * t ** 2 / 2, rtol=1e-9)
        assert r.csv_path is None and r.mat_path is None


def test_connection_by_name_and_event_on_tunable_parameter(fmu_dir: Path,
                                                           test_fmus: dict[str, Path],
                                                           tmp_path: Path) -> None:
    raw = _plant_and_source(test_fmus, events=[{"time": 0.02, "variable": "source.amplitude",
                                                "value": 0.0}])
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert [str(c) for c in sc.connections] == ["source.F_dist_y -> plant.F_dist_y"]
    d = run_scenario(sc, tmp_path).data
    k = np.arange(26)
    # the source's output at t_k comes from its step at t_{k-1}: the event at step 20 shows
    # in its output from t_21 on
    np.testing.assert_array_equal(d["source.F_dist_y"], np.where(k <= 20, HOVER_FORCE, 0.0))
    # the plant input is set from that output at the same communication point (Jacobi)
    np.testing.assert_array_equal(d["plant.F_dist_y"], d["source.F_dist_y"])
    # doStep(t_k, h) with t_k = k*h exactly, once per step
    assert d["source.last_t"].tolist() == [-1.0] + [i * H for i in range(25)]
    assert d["source.n_done"].tolist() == list(range(26))
    # hover while the force holds, then free fall from t_21
    y, fall = d["plant.Y"], np.maximum(k - 21, 0) * H
    assert np.all(np.abs(y[k <= 21]) < 1e-12)
    np.testing.assert_allclose(y[k > 21], -G * fall[k > 21] ** 2 / 2, rtol=1e-6)


def test_event_on_input_applies_at_its_step(fmu_dir: Path) -> None:
    raw = {"scenario": {"name": "evt", "stop_time": 0.025, "step_size": H},
           "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"],
                              "parameters": {"F_dist_y": HOVER_FORCE}}},
           "events": [{"time": 0.02, "variable": "plant.F_dist_y", "value": 0}],
           "record": {"variables": ["plant.Y", "plant.F_dist_y"]}}
    d = run_scenario(scenario_from_dict(raw, fmu_dir=fmu_dir)).data
    k = np.arange(26)
    np.testing.assert_array_equal(d["plant.F_dist_y"], np.where(k < 20, HOVER_FORCE, 0.0))
    y, fall = d["plant.Y"], np.maximum(k - 20, 0) * H
    assert np.all(np.abs(y[k <= 20]) < 1e-12)
    np.testing.assert_allclose(y[k > 20], -G * fall[k > 20] ** 2 / 2, rtol=1e-6)


def test_explicit_connection_resolves_ambiguous_sources(fmu_dir: Path,
                                                        test_fmus: dict[str, Path]) -> None:
    raw = _plant_and_source(test_fmus, stop_time=0.003)
    raw["fmus"]["source2"] = {"fmu": str(test_fmus["source"]), "unconnected": ["offset"]}
    with pytest.raises(ScenarioError, match=r"plant\.F_dist_y has several same-named sources"):
        scenario_from_dict(raw, fmu_dir=fmu_dir)
    raw["connections"] = {"explicit": [["source2.F_dist_y", "plant.F_dist_y"]]}
    raw["record"] = {"variables": ["plant.F_dist_y"]}
    d = run_scenario(scenario_from_dict(raw, fmu_dir=fmu_dir)).data
    assert d["plant.F_dist_y"].tolist() == [0.0] * 4  # from source2 (amplitude 0), not source


def test_auto_false_leaves_inputs_at_their_start_values(fmu_dir: Path,
                                                        test_fmus: dict[str, Path]) -> None:
    raw = _plant_and_source(test_fmus, stop_time=0.003, connections={"auto": False})
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert sc.connections == ()
    d = run_scenario(sc).data
    assert d["plant.F_dist_y"].tolist() == [0.0] * 4
    np.testing.assert_allclose(d["plant.Y"], -G * d["time"] ** 2 / 2, rtol=1e-9)


# ----------------------------------------------------------------------------- failures
def test_failure_mid_run_keeps_results(fmu_dir: Path, test_fmus: dict[str, Path],
                                       tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    raw = _plant_and_source(test_fmus, stop_time=0.1)
    raw["fmus"]["source"]["parameters"]["fail_time"] = 0.05
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    with caplog.at_level(logging.DEBUG, logger="orchestrator.fmu"):
        with pytest.raises(FmuCallError) as info:
            run_scenario(sc, tmp_path)
    exc = info.value
    msg = str(exc)
    assert "instance source" in msg and "t = 0.05 s" in msg and "fmi2DoStep" in msg
    assert "MtSource refuses the step at t = 0.05" in msg and "\n" not in msg
    assert exc.instance == "source" and exc.time == 0.05 and exc.status == 2  # discard
    # the FMU's message also went to Python logging, at debug level: the error carries it,
    # so a user sees it once (in `orchestrate: error: ...`)
    fmu_records = [r for r in caplog.records if r.name == "orchestrator.fmu.source" and "refuses" in r.getMessage()]
    assert fmu_records and all(r.levelno == logging.DEBUG for r in fmu_records)
    # results up to the last good communication point are kept
    res = exc.result
    assert res is not None and not res.completed
    assert res.reached_time == 0.05 and res.n_steps == 50
    # ... in <out>/<name>.incomplete/ (orchestrator.results), named by the result
    assert res.csv_path == tmp_path / "pair.incomplete" / "pair.csv"
    assert not (tmp_path / "pair").exists()
    assert res.csv_path is not None
    rows = read_csv(res.csv_path)
    assert rows["time"].tolist() == [k * H for k in range(51)]
    mat = scipy.io.loadmat(str(res.mat_path))
    np.testing.assert_array_equal(mat["time"].ravel(), rows["time"])
    np.testing.assert_array_equal(mat["plant_Y"].ravel(), rows["plant.Y"])


def test_failed_initialization_is_reported(fmu_dir: Path) -> None:
    raw = {"scenario": {"name": "badinit", "stop_time": 0.002, "step_size": H},
           "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"], "parameters": {"m": -1.0}}}}
    with pytest.raises(FmuCallError, match=r"instance plant \(ShaftPlantCurrent\) failed during "
                                           r"initialization: fmi2ExitInitializationMode"):
        run_scenario(scenario_from_dict(raw, fmu_dir=fmu_dir))


def test_repeated_runs_and_failures_keep_the_interpreter_intact(fmu_dir: Path) -> None:
    """PythonFMU 0.7 corrupts a Python host on a second instantiation of an FMU and on
    freeing an instance after fmi2Fatal; the master works around both.  Checked in a fresh
    interpreter, since the failure mode is a segmentation fault (often at a later GC)."""
    script = textwrap.dedent("""
        import gc, sys
        from orchestrator.errors import FmuCallError
        from orchestrator.master import run_scenario
        from orchestrator.scenario import scenario_from_dict
        fmu_dir = sys.argv[1]
        def scenario(params, n=2):
            fmus = {f"p{i}": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"], "parameters": params} for i in range(n)}
            return scenario_from_dict({"scenario": {"name": "s", "stop_time": 0.003,
                                                    "step_size": 0.001}, "fmus": fmus},
                                      fmu_dir=fmu_dir)
        for n in range(3):
            try:
                run_scenario(scenario({"m": -1.0}))
                raise SystemExit("initialization did not fail")
            except FmuCallError:
                pass
            gc.collect()
            junk = [dict(a=i) for i in range(50000)]
            del junk
            gc.collect()
            r = run_scenario(scenario({}))
            print(repr(float(r.data["p1.Y"][-1])), flush=True)
        gc.collect()
        print("OK", flush=True)
    """)
    proc = subprocess.run([sys.executable, "-c", script, str(fmu_dir)], capture_output=True,
                          text=True, timeout=120, cwd=str(fmu_dir))
    assert proc.returncode == 0, f"rc={proc.returncode}\n{proc.stdout}\n{proc.stderr[-3000:]}"
    lines = proc.stdout.strip().splitlines()
    assert lines[-1] == "OK" and len(lines) == 4
    for line in lines[:-1]:
        assert float(line) == pytest.approx(-G * 0.003 ** 2 / 2, rel=1e-9)


def test_fingerprint_mismatch_is_refused(fmu_dir: Path, test_fmus: dict[str, Path]) -> None:
    raw = {"scenario": {"name": "fp", "stop_time": 0.002, "step_size": H},
           "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"]},
                    "other": {"fmu": str(test_fmus["foreign"])}}}
    with pytest.raises(ScenarioError, match="model_sha256") as info:
        scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert "plant (ShaftPlantCurrent.fmu)" in str(info.value)
    assert "other (MtForeign.fmu): different" in str(info.value)
    # same FMU twice: same fingerprint, accepted
    raw["fmus"]["other"] = {"fmu": "ShaftPlantCurrent", "unconnected": ["*"]}
    scenario_from_dict(raw, fmu_dir=fmu_dir)


_BAD: list[tuple[str, Any, tuple[str, ...]]] = [
    ("top-level typo", lambda r: r.update(scenaro={}), ("'scenaro'", "scenario")),
    ("scenario typo", lambda r: r["scenario"].update(stop_tme=1), ("'stop_tme'", "stop_time")),
    ("fmu typo", lambda r: r["fmus"]["plant"].update(paramters={}), ("'paramters'", "parameters")),
    ("connections typo", lambda r: r.update(connections={"explict": []}), ("'explict'", "explicit")),
    ("event typo", lambda r: r.update(events=[{"time": 0.0, "variable": "source.amplitude",
                                               "valeu": 1}]), ("'valeu'", "value")),
    ("record typo", lambda r: r.update(record={"variabels": []}), ("'variabels'", "variables")),
    ("stop_time type", lambda r: r["scenario"].update(stop_time="0.01"), ("stop_time", "number")),
    ("missing step", lambda r: r["scenario"].pop("step_size"), ("step_size",)),
    ("missing name", lambda r: r["scenario"].pop("name"), ("'name'",)),
    ("zero step", lambda r: r["scenario"].update(step_size=0.0), ("step_size = 0.0", "> 0")),
    ("negative stop", lambda r: r["scenario"].update(stop_time=-1.0), ("stop_time = -1.0", "> 0")),
    ("stop not multiple", lambda r: r["scenario"].update(stop_time=0.0105), ("not a multiple",)),
    ("missing fmu", lambda r: r["fmus"]["plant"].update(fmu="NoSuchModel"),
     ("NoSuchModel", "orchestrate build")),
    ("missing fmu path", lambda r: r["fmus"]["plant"].update(fmu="nowhere/x.fmu"), ("x.fmu",)),
    ("unknown parameter", lambda r: r["fmus"]["plant"].update(parameters={"Y0": 1e-4}),
     ("Y0", "Y_0")),
    ("bad parameter value", lambda r: r["fmus"]["plant"].update(parameters={"Y_0": "up"}),
     ("Y_0", "'up'")),
    ("output as parameter", lambda r: r["fmus"]["plant"].update(parameters={"Y": 0.0}),
     ("plant.Y", "causality output")),
    ("unknown instance in connection",
     lambda r: r.update(connections={"explicit": [["source.F_dist_y", "plnt.F_dist_y"]]}),
     ("plnt", "close matches: plant")),
    ("unknown variable in connection",
     lambda r: r.update(connections={"explicit": [["source.F_dist", "plant.F_dist_y"]]}),
     ("F_dist", "F_dist_y")),
    ("connect to non-input",
     lambda r: r.update(connections={"explicit": [["source.F_dist_y", "plant.Y"]]}),
     ("plant.Y", "not an input")),
    ("connect from non-output",
     lambda r: r.update(connections={"explicit": [["plant.F_dist_y", "source.offset"]]}),
     ("plant.F_dist_y", "not an output")),
    ("unknown event variable",
     lambda r: r.update(events=[{"time": 0.0, "variable": "source.amplitud", "value": 1}]),
     ("amplitud", "amplitude")),
    ("event on fixed parameter",
     lambda r: r.update(events=[{"time": 0.001, "variable": "plant.Y_0", "value": 1e-4}]),
     ("plant.Y_0", "causality parameter and variability fixed")),
    ("event on output",
     lambda r: r.update(events=[{"time": 0.001, "variable": "source.last_t", "value": 1}]),
     ("source.last_t", "causality output")),
    ("event off grid",
     lambda r: r.update(events=[{"time": 0.0015, "variable": "source.amplitude", "value": 1}]),
     ("source.amplitude", "not on the communication grid")),
    ("event after stop",
     lambda r: r.update(events=[{"time": 1.0, "variable": "source.amplitude", "value": 1}]),
     ("source.amplitude", "stop_time")),
    ("event on connected input",
     lambda r: r.update(events=[{"time": 0.001, "variable": "plant.F_dist_y", "value": 1}]),
     ("plant.F_dist_y", "fed by a connection")),
    ("unknown record variable", lambda r: r.update(record={"variables": ["plant.Yy"]}),
     ("'Yy'", "close matches: Y")),
    ("unknown record instance", lambda r: r.update(record={"variables": ["plante.*"]}),
     ("plante",)),
    ("Ta not divisible", lambda r: r["scenario"].update(step_size=3e-4, stop_time=3e-3),
     ("communication step h = 0.0003", "does not divide Ta = 0.001", "instance source")),
]


@pytest.mark.parametrize("mutate, needles", [(m, n) for _, m, n in _BAD],
                         ids=[i for i, _, _ in _BAD])
def test_scenario_errors_name_the_offending_item(fmu_dir: Path, test_fmus: dict[str, Path],
                                                 tmp_path: Path, mutate: Any,
                                                 needles: tuple[str, ...]) -> None:
    raw = _plant_and_source(test_fmus)
    raw["record"] = {"variables": ["plant.Y"]}
    scenario_from_dict(raw, fmu_dir=fmu_dir, base_dir=tmp_path)  # the base case is valid
    mutate(raw)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(raw, fmu_dir=fmu_dir, base_dir=tmp_path, label="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: ") and "\n" not in msg
    for needle in needles:
        assert needle in msg


def test_metrics_and_plot_tables_are_checked_at_load_and_kept(fmu_dir: Path) -> None:
    metrics = {"sample_period": H, "health": {"touchdown": "plant.touchdown"}}
    plot = {"kind": "timeseries", "columns": ["plant.Y"]}
    raw = {"scenario": {"name": "m", "stop_time": 0.002, "step_size": H},
           "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"]}},
           "metrics": metrics, "plot": plot}
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert dict(sc.metrics) == metrics and dict(sc.plot) == plot
    # checked before the run: unknown keys, and layouts whose columns are not recorded
    for table, value, words in (("metrics", {"anything": [1, 2]}, "'anything' in [metrics]"),
                                ("plot", {"kind": "fig2"}, "'controller.Y_ref' (drawn by")):
        with pytest.raises(ScenarioError, match=re.escape(words)):
            scenario_from_dict({**raw, table: value}, fmu_dir=fmu_dir)


def test_overrides_are_applied_before_validation(fmu_dir: Path, test_fmus: dict[str, Path],
                                                 tmp_path: Path) -> None:
    path = tmp_path / "pair.toml"
    path.write_text(textwrap.dedent(f"""
        [scenario]
        name = "pair"
        stop_time = 0.01
        step_size = 0.001
        [fmus.plant]
        fmu = "ShaftPlantCurrent"
        unconnected = ["*"]
        [fmus.source]
        fmu = "{test_fmus['source'].name}"
        unconnected = ["offset"]
    """))
    (tmp_path / test_fmus["source"].name).write_bytes(test_fmus["source"].read_bytes())
    sc = load_scenario(path, fmu_dir, {"scenario.stop_time": "0.005", "plant.Y_0": "-1e-4",
                                       "source.amplitude": 2.5})
    assert sc.n_steps == 5 and sc.instance("plant").parameters["Y_0"] == -1e-4
    assert sc.instance("source").parameters["amplitude"] == 2.5
    assert sc.instance("source").fmu == (tmp_path / test_fmus["source"].name).resolve()
    with pytest.raises(ScenarioError, match=r"does not divide Ta = 0\.0025 s of instance source"):
        load_scenario(path, fmu_dir, {"source.Ta": "0.0025", "scenario.step_size": "0.001"})
    with pytest.raises(ScenarioError, match="unknown instance 'plnt'.*close matches: plant"):
        load_scenario(path, fmu_dir, {"plnt.Y_0": "0"})
    with pytest.raises(ScenarioError, match="unknown built-in scenario 'plant-drp'.*plant-drop"):
        load_scenario("plant-drp", fmu_dir)


def test_the_sampling_period_checked_is_the_one_the_fmu_declares(fmu_dir: Path, test_fmus: dict[str, Path],
                                                                 tmp_path: Path) -> None:
    """The master knows no parameter name: the same FMU with a parameter ``Ta`` is checked when
    its model description declares ``Ta`` its sampling period, and not without the declaration."""
    from orchestrator.fmu_interface import read_interface

    declared, undeclared = read_interface(test_fmus["source"]), read_interface(test_fmus["undeclared"])
    assert dict(declared.declared) == {"samplingPeriod": "Ta"} and not undeclared.declared
    assert "Ta" in undeclared.variables
    for name in ("ShaftControllerCurrent", "ShaftControllerVoltage", "ShaftControllerPID"):
        period = read_interface(fmu_dir / f"{name}.fmu").declared_variable("samplingPeriod")
        assert period is not None and period.name == "Ta"
    assert "samplingPeriod" not in read_interface(fmu_dir / "ShaftPlantCurrent.fmu").declared
    assert read_interface(fmu_dir / "ShaftPlantCurrent.fmu").declared["modelFingerprint"] == "model_sha256"
    for which, fails in (("source", True), ("undeclared", False)):
        raw = _plant_and_source(test_fmus, stop_time=0.003)
        raw["fmus"]["source"]["fmu"] = str(test_fmus[which])
        raw["fmus"]["source"]["parameters"]["Ta"] = 0.0025
        if fails:
            with pytest.raises(ScenarioError, match=r"does not divide Ta = 0\.0025 s of instance source"):
                scenario_from_dict(raw, fmu_dir=fmu_dir, base_dir=tmp_path)
        else:
            assert scenario_from_dict(raw, fmu_dir=fmu_dir, base_dir=tmp_path).instance("source").parameters["Ta"] \
                == 0.0025


# ----------------------------------------------------------------------------- CLI
def test_cli_list_and_run(fmu_dir: Path, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert any(line.strip().startswith("plant-drop") and "backup bearing" in line
               for line in out.splitlines())
    rc = cli.main(["run", "plant-drop", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
                   "--set", "scenario.stop_time=0.005", "--set", "plant.Y_0=-1e-5"])
    assert rc == 0
    csv_path = tmp_path / "plant-drop" / "plant-drop.csv"
    assert str(csv_path) in capsys.readouterr().out
    data = read_csv(csv_path)
    assert data["time"].tolist() == [k * H for k in range(6)]
    np.testing.assert_allclose(data["plant.Y"], -1e-5 - G * data["time"] ** 2 / 2, rtol=1e-9)
    assert (tmp_path / "plant-drop" / "plant-drop.mat").is_file()


def test_cli_bad_scenario_prints_one_error_line(fmu_dir: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "bad"\nstop_time = 0.01\nstep_sise = 0.001\n'
                   '[fmus.plant]\nfmu = "ShaftPlantCurrent"\nunconnected = ["*"]\n')
    rc = cli.main(["run", str(bad), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)])
    assert rc != 0
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("orchestrate: error:")]
    assert len(errors) == 1
    assert "'step_sise'" in errors[0] and "step_size" in errors[0]
    rc = cli.main(["run", "plant-drop", "--fmu-dir", str(fmu_dir), "--set", "plant.Y0=1"])
    assert rc != 0
    err = capsys.readouterr().err
    assert err.count("orchestrate: error:") == 1 and "Y0" in err and "Y_0" in err


def test_cli_run_failure_keeps_files(fmu_dir: Path, test_fmus: dict[str, Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "fail.toml"
    path.write_text(textwrap.dedent(f"""
        [scenario]
        name = "fail"
        stop_time = 0.01
        step_size = 0.001
        [fmus.plant]
        fmu = "ShaftPlantCurrent"
        unconnected = ["*"]
        [fmus.source]
        fmu = "{test_fmus['source']}"
        unconnected = ["offset"]
        [fmus.source.parameters]
        amplitude = {HOVER_FORCE!r}
        fail_time = 0.004
    """))
    rc = cli.main(["run", str(path), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)])
    assert rc != 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("orchestrate: error:")]
    assert len(lines) == 1 and "instance source" in lines[0] and "t = 0.004 s" in lines[0]
    kept = tmp_path / "fail.incomplete"  # marked incomplete, next to where results would go
    assert read_csv(kept / "fail.csv")["time"].tolist() == [k * H for k in range(5)]
    assert (kept / "fail.mat").is_file() and "t = 0.004 s" in (kept / "INCOMPLETE.txt").read_text()
    assert not (tmp_path / "fail").exists()


def test_master_error_is_runtime_error_and_scenario_error_is_value_error() -> None:
    assert issubclass(FmuCallError, MasterError) and issubclass(MasterError, RuntimeError)
    assert issubclass(ScenarioError, ValueError)
