"""Two builds of our packages in one process: shared when equal, refused when different.

Every FMU bundles ``maglev_shaft``, ``maglev_fmi`` and ``maglev_plant`` or ``maglev_control``
as top-level packages; one Python process imports a package once, so an FMU built from other
sources would run the first FMU's code.  The boot module compares (``resources/bundle.json``,
``orchestrator.fmu_build.embedding``), the master compares the FMUs' ``bundle_sha256`` before any step.

The "other build" is made as a user would make it: ``build_fmu`` in a fresh process whose
``maglev_control`` is a copy of this checkout's with one added line (PYTHONPATH in front of the
editable install).  It ships no compiled kernels (no ``kernel_cache``): it is only
instantiated here.  Each FMI check runs in a fresh plain FMPy process.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest

import maglev_control
from orchestrator import cli
from orchestrator.errors import ScenarioError
from orchestrator.scenario import scenario_from_dict

_BUILD = r"""
import sys
from pathlib import Path
import maglev_control
from orchestrator.fmu_build.build import FMU_SPECS, build_fmu
assert maglev_control.__file__.startswith(sys.argv[2]), maglev_control.__file__
for spec in FMU_SPECS:
    if spec.model_name in sys.argv[3:]:
        build_fmu(spec, Path(sys.argv[1]))
"""

#: argv[1]: JSON list of steps; prints one JSON line with what each step gave
_HOST = r"""
import json, os, shutil, sys
from ctypes import byref
import fmpy
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy
out, keep = [], []
for item in json.loads(sys.argv[1]):
    if "import" in item:              # the host itself imports a package first
        out.append({"imported": __import__(item["import"]).__file__})
        continue
    if "module_file" in item:         # imported now if not yet
        out.append({"file": __import__(item["module_file"], fromlist=["_"]).__file__})
        continue
    if item.get("no_checkout"):       # as a user's environment: no editable install of ours
        sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in str(getattr(f, "__module__", ""))
                            and "__editable__" not in type(f).__module__]
        out.append({"meta_path": [repr(f) for f in sys.meta_path]})
        continue
    if item.get("simulate"):          # simulate_fmu extracts and deletes its folder
        res = fmpy.simulate_fmu(item["fmu"], stop_time=0.003, step_size=1e-3)
        out.append({"fmu": item["fmu"], "ok": True, "rows": len(res)})
        continue
    md = read_model_description(item["fmu"])
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = str(extract(item["fmu"]))
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(
        lambda env, inst, status, cat, msg, log=log: log.append([int(status), msg.decode("utf-8", "replace")]))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    keep.append(cb)
    rec = {"fmu": item["fmu"], "unzipdir": unzipdir, "log": log}
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="inst")
    try:
        s.instantiate(callbacks=cb)
    except Exception as exc:
        rec.update(ok=False, error=str(exc))
        out.append(rec)
        continue
    if item.get("instantiate_only"):  # PythonFMU's binary: a stand-in slave has no variables
        rec["ok"] = True
        out.append(rec)
        continue
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    rec["bundle_sha256"] = s.getString([vrs["bundle_sha256"]])[0].decode()
    if item.get("steps"):
        s.exitInitializationMode()
        for k in range(item["steps"]):
            s.doStep(k * 1e-3, 1e-3)
        rec["outputs"] = s.getReal([vrs[n] for n in ("i_x_p", "Y_ref")])
        s.terminate()
    s.freeInstance()
    if item.get("remove"):
        shutil.rmtree(unzipdir)
    rec["ok"] = True
    out.append(rec)
tags = {n: getattr(m, "__maglev_bundle__", None) for n, m in sorted(sys.modules.items())
        if n.startswith(("maglev_", "shaft_"))}
print(json.dumps({"steps": out, "tags": tags}), flush=True)
sys.stderr.flush()
os._exit(0)   # PythonFMU 0.7's binary may abort at normal exit (docs/native_wrapper.md)
"""


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("NUMBA_", "MAGLEV_")) and k != "PYTHONPATH"}
    env["MAGLEV_NUMBA_CACHE_DIR"] = str(tmp_path / "user-cache")
    env.update(extra)
    return env


def _host(steps: list[dict[str, Any]], tmp_path: Path, **env: str) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-c", _HOST, json.dumps(steps)], cwd=tmp_path,
                          env=_env(tmp_path, **env), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["stderr"] = proc.stderr
    return res


def _bundle(fmu: Path) -> dict[str, str]:
    with zipfile.ZipFile(fmu) as z:
        return json.loads(z.read("resources/bundle.json"))


@pytest.fixture(scope="module")
def patched_src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding a copy of this checkout's ``maglev_control`` with one more line."""
    src = tmp_path_factory.mktemp("patched_src")
    pkg = Path(maglev_control.__file__).parent
    shutil.copytree(pkg, src / "maglev_control", ignore=shutil.ignore_patterns("__pycache__"))
    with (src / "maglev_control" / "pid.py").open("a", encoding="utf-8") as f:
        f.write("\nPATCHED_BUILD = True  # another checkout (tests/fmu/test_bundle_collision.py)\n")
    return src


@pytest.fixture(scope="module")
def other_build(patched_src: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """ShaftControllerCurrent and ShaftControllerPID built from the patched ``maglev_control``."""
    out = tmp_path_factory.mktemp("other_build")
    env = _env(out, PYTHONPATH=str(patched_src))
    proc = subprocess.run([sys.executable, "-c", _BUILD, str(out), str(patched_src),
                           "ShaftControllerCurrent", "ShaftControllerPID"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def other_build_pythonfmu(patched_src: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The other build's ShaftControllerPID with PythonFMU's own binary (no native wrapper)."""
    out = tmp_path_factory.mktemp("other_build_pythonfmu")
    env = _env(out, PYTHONPATH=str(patched_src), MAGLEV_NATIVE_WRAPPER="0")
    proc = subprocess.run([sys.executable, "-c", _BUILD, str(out), str(patched_src), "ShaftControllerPID"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with zipfile.ZipFile(out / "ShaftControllerPID.fmu") as z:
        assert "binaries/linux64/ShaftControllerPID.python.so" not in z.namelist()
    return out


def test_the_other_build_differs_only_in_maglev_control(fmu_dir: Path, other_build: Path) -> None:
    for name in ("ShaftControllerCurrent", "ShaftControllerPID"):
        ours, theirs = _bundle(fmu_dir / f"{name}.fmu"), _bundle(other_build / f"{name}.fmu")
        assert set(ours) == set(theirs) == {"maglev_shaft", "maglev_fmi", "maglev_control",
                                            "shaft_controller_" + name[len("ShaftController"):].lower()}
        assert {k for k in ours if ours[k] != theirs[k]} == {"maglev_control"}
        with zipfile.ZipFile(other_build / f"{name}.fmu") as z:
            assert b"PATCHED_BUILD" in z.read("resources/maglev_control/pid.py")


@pytest.mark.parametrize("order", [("ShaftControllerCurrent", "ShaftControllerPID"),
                                   ("ShaftControllerPID", "ShaftControllerCurrent")],
                         ids=["current-first", "pid-first"])
def test_fmus_of_one_build_share_their_packages(fmu_dir: Path, tmp_path: Path,
                                                order: tuple[str, str]) -> None:
    """The identical pair: both start and step; the second uses the first's maglev_control
    (its recorded origin), and each FMU's bundle_sha256 is its modelDescription's value."""
    res = _host([{"fmu": str(fmu_dir / f"{n}.fmu"), "steps": 3} for n in order], tmp_path)
    first, second = res["steps"]
    assert first["ok"] and second["ok"], res
    for rec, name in zip(res["steps"], order, strict=True):
        listing = ";".join(f"{k}={v}" for k, v in _bundle(fmu_dir / f"{name}.fmu").items())
        assert rec["bundle_sha256"] == listing
        assert all(abs(v) < 1e3 for v in rec["outputs"])
        assert not [m for status, m in rec["log"] if status >= 3], rec["log"]
    tag = res["tags"]["maglev_control"]
    assert tag["sha256"] == _bundle(fmu_dir / f"{order[0]}.fmu")["maglev_control"]
    assert tag["origin"] == f"FMU {order[0]} ({first['unzipdir']}/resources)"


def _assert_refused(rec: dict[str, Any], name: str, ours: str, theirs: str, theirs_origin: str) -> str:
    """The refused instantiation: FMPy's error, and our wrapper's log line (status error)."""
    assert not rec["ok"] and "instantiate" in rec["error"].lower(), rec
    errors = [m for status, m in rec["log"] if status == 3]      # fmi2Error
    assert errors, rec["log"]
    text = errors[-1]
    for part in (f"FMU {name} cannot start in this process", "maglev_control", ours[:16], theirs[:16],
                 f"{rec['unzipdir']}/resources", theirs_origin, "from one checkout",
                 "separate processes"):
        assert part in text, (part, text)
    return text


@pytest.mark.parametrize("other_first", [False, True], ids=["ours-first", "other-first"])
def test_a_different_build_of_a_bundled_package_is_refused(fmu_dir: Path, other_build: Path,
                                                           tmp_path: Path, other_first: bool) -> None:
    """ShaftControllerCurrent and the other build's ShaftControllerPID (or the reverse pair) in
    one FMPy process: the second refuses to instantiate, naming maglev_control, both hashes and
    origins, and what to do; the process stays alive and exits 0."""
    first = (other_build if other_first else fmu_dir) / "ShaftControllerCurrent.fmu"
    second = (fmu_dir if other_first else other_build) / "ShaftControllerPID.fmu"
    res = _host([{"fmu": str(first)}, {"fmu": str(second)}], tmp_path)
    one, two = res["steps"]
    assert one["ok"], one
    _assert_refused(two, "ShaftControllerPID", _bundle(second)["maglev_control"],
                    _bundle(first)["maglev_control"],
                    f"FMU ShaftControllerCurrent ({one['unzipdir']}/resources)")
    # the process still holds the first FMU's package, unchanged
    assert res["tags"]["maglev_control"]["sha256"] == _bundle(first)["maglev_control"]


def test_refused_under_pythonfmus_binary_too(fmu_dir: Path, other_build_pythonfmu: Path,
                                            tmp_path: Path) -> None:
    """PythonFMU's binary forwards no log without debug logging: the stand-in slave writes the
    same message once to standard error."""
    second = other_build_pythonfmu / "ShaftControllerPID.fmu"
    res = _host([{"fmu": str(fmu_dir / "ShaftControllerCurrent.fmu")},
                 {"fmu": str(second), "instantiate_only": True}], tmp_path)
    first = res["steps"][0]
    line = next(ln for ln in res["stderr"].splitlines() if "cannot start in this process" in ln)
    for part in ("FMU ShaftControllerPID", "maglev_control", _bundle(second)["maglev_control"][:16],
                 _bundle(fmu_dir / "ShaftControllerCurrent.fmu")["maglev_control"][:16],
                 f"FMU ShaftControllerCurrent ({first['unzipdir']}/resources)", "separate processes"):
        assert part in line, (part, line)


def test_two_builds_of_one_model_are_refused(fmu_dir: Path, other_build: Path, tmp_path: Path) -> None:
    """The same model from two builds: the entry modules have different names (each runs its
    check), so the second refuses instead of running the first's slave class."""
    ours, theirs = fmu_dir / "ShaftControllerCurrent.fmu", other_build / "ShaftControllerCurrent.fmu"
    with zipfile.ZipFile(ours) as a, zipfile.ZipFile(theirs) as b:
        assert a.read("resources/slavemodule.txt") != b.read("resources/slavemodule.txt")
    res = _host([{"fmu": str(ours)}, {"fmu": str(theirs)}], tmp_path)
    assert res["steps"][0]["ok"]
    _assert_refused(res["steps"][1], "ShaftControllerCurrent",
                    _bundle(theirs)["maglev_control"], _bundle(ours)["maglev_control"],
                    f"FMU ShaftControllerCurrent ({res['steps'][0]['unzipdir']}/resources)")


def test_the_recorded_hash_holds_after_the_folder_is_deleted(fmu_dir: Path, other_build: Path,
                                                             tmp_path: Path) -> None:
    """simulate_fmu deletes the first FMU's folder; the hash recorded at its start still
    decides: the same build's PID FMU runs, the other build's is refused."""
    current = str(fmu_dir / "ShaftControllerCurrent.fmu")
    res = _host([{"fmu": current, "simulate": True},
                 {"fmu": str(other_build / "ShaftControllerPID.fmu")},
                 {"fmu": str(fmu_dir / "ShaftControllerPID.fmu"), "steps": 2}], tmp_path)
    ran, refused, same = res["steps"]
    assert ran["ok"] and ran["rows"] == 4
    assert refused["ok"] is False and same["ok"], res["steps"]
    text = [m for status, m in refused["log"] if status == 3][-1]
    assert _bundle(fmu_dir / "ShaftControllerCurrent.fmu")["maglev_control"][:16] in text
    assert "FMU ShaftControllerCurrent (" in text


def test_a_shared_package_finds_its_submodules_after_the_folder_is_deleted(fmu_dir: Path,
                                                                         tmp_path: Path) -> None:
    """ShaftControllerCurrent imports maglev_control, simulate_fmu deletes its folder; the PID
    FMU shares the package. A submodule imported only now (maglev_control.shaft_controller_pid,
    which no slave imports) comes from the PID FMU's own identical copy, not from a checkout
    (no editable install in this process)."""
    res = _host([{"no_checkout": True},
                 {"fmu": str(fmu_dir / "ShaftControllerCurrent.fmu"), "simulate": True},
                 {"fmu": str(fmu_dir / "ShaftControllerPID.fmu"), "steps": 1},
                 {"module_file": "maglev_control.shaft_controller_pid"}, {"module_file": "maglev_control"}],
                tmp_path)
    assert not any("editable" in f.lower() for f in res["steps"][0]["meta_path"])
    assert res["steps"][1]["ok"] and res["steps"][2]["ok"], res["steps"]
    late, package = res["steps"][3]["file"], res["steps"][4]["file"]
    assert late == f"{res['steps'][2]['unzipdir']}/resources/maglev_control/shaft_controller_pid.py"
    assert not Path(package).exists()                     # the first FMU's package, folder deleted
    assert res["tags"]["maglev_control"]["origin"].startswith("FMU ShaftControllerCurrent (")


def test_a_package_the_host_imported_itself(fmu_dir: Path, patched_src: Path, tmp_path: Path) -> None:
    """A host process that imported maglev_control itself: from this checkout (the FMU's own
    sources) the FMU runs; from another copy it is refused, naming that copy's folder."""
    pid = str(fmu_dir / "ShaftControllerPID.fmu")
    same = _host([{"import": "maglev_control"}, {"fmu": pid, "steps": 2}], tmp_path)
    assert same["steps"][0]["imported"] == maglev_control.__file__
    assert same["steps"][1]["ok"], same["steps"][1]
    other = _host([{"import": "maglev_control"}, {"fmu": pid}], tmp_path, PYTHONPATH=str(patched_src))
    assert other["steps"][0]["imported"].startswith(str(patched_src))
    text = [m for status, m in other["steps"][1]["log"] if status == 3][-1]
    assert str(patched_src / "maglev_control") in text and "maglev_control" in text
    assert _bundle(Path(pid))["maglev_control"][:16] in text


# ----------------------------------------------------------------------------- the master
def _pair(first: Path, second: Path) -> dict[str, Any]:
    return {"scenario": {"name": "pair", "stop_time": 0.002, "step_size": 1e-3},
            "fmus": {"current": {"fmu": str(first), "unconnected": ["*"]},
                     "pid": {"fmu": str(second), "unconnected": ["*"]}}}


def test_master_refuses_mismatched_bundles_before_any_step(fmu_dir: Path, other_build: Path,
                                                           tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    ours, theirs = fmu_dir / "ShaftControllerCurrent.fmu", other_build / "ShaftControllerPID.fmu"
    scenario_from_dict(_pair(ours, fmu_dir / "ShaftControllerPID.fmu"), fmu_dir=fmu_dir)   # one build: fine
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_pair(ours, theirs), fmu_dir=fmu_dir)
    text = str(info.value)
    assert "\n" not in text and "maglev_control" in text
    for part in (f"current ({ours.name})", f"pid ({theirs.name})", _bundle(ours)["maglev_control"][:16],
                 _bundle(theirs)["maglev_control"][:16], "one checkout", "separate processes"):
        assert part in text, (part, text)
    # the CLI: exit status non-zero, one line, no run started
    toml = tmp_path / "pair.toml"
    toml.write_text('[scenario]\nname = "pair"\nstop_time = 0.002\nstep_size = 0.001\n' + "".join(
        f'[fmus.{name}]\nfmu = "{path}"\nunconnected = ["*"]\n' for name, path in (("current", ours), ("pid", theirs))))
    out = tmp_path / "out"
    rc = cli.main(["run", str(toml), "--fmu-dir", str(fmu_dir), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "maglev_control" in err, err
    assert not out.exists() or not list(out.rglob("*.csv"))
