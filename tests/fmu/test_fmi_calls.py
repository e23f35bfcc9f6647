"""Calls the FMI standard allows to fail, made on the built FMUs: error statuses, no crash.

* ``tests/c_host/fmi_calls.c``, a C host compiled here with the system ``cc`` (under
  AddressSanitizer and UndefinedBehaviorSanitizer where the compiler has them), run in fresh
  processes under ``env -i PATH=/usr/bin:/bin``: NULL arrays with ``nvr > 0`` for every getter and
  setter and NULL pointers of the FMU-state and status functions; two FMUs instantiated for
  the first time at once by two threads (several runs); a state of another FMU, malformed
  bytes, bytes with an impossible mass; non-finite and negative communication points, the
  first step at the start time; another GUID.
* The boot module changes no interpreter-wide dlopen flag where the FMU's bridge is mapped
  (another thread's extension import in that window failed).
* Through FMPy: ``min``/``max`` of the Integer parameters in ``modelDescription.xml``, values
  outside them refused with ``fmi2Error`` (also those a host's 32-bit wrap produces), and the
  checks of deserialized states.
"""
from __future__ import annotations

import json
import struct
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmu_helpers import proxied_callbacks

from orchestrator.fmu_build.host_support import detect_host_support
from orchestrator.fmu_build.native_build import find_compiler

SOURCE = Path(__file__).resolve().parents[1] / "c_host" / "fmi_calls.c"
#: the serialized state's header (orchestrator/fmu_build/native/bridge.c)
HEADER = 152


@pytest.fixture(scope="module")
def fmi_calls(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The harness, with the sanitizers where the compiler has them."""
    cc = find_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc) on this machine")
    exe = tmp_path_factory.mktemp("fmi_calls") / "fmi_calls"
    base = [str(cc), "-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(SOURCE)]
    done = subprocess.run([*base[:4], "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                           *base[4:], "-ldl", "-lpthread"], capture_output=True, text=True, check=False)
    if done.returncode != 0:              # no sanitizer runtime: the plain build must work
        subprocess.run([*base, "-ldl", "-lpthread"], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def unzipped(fmu_paths: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Any]]:
    out = {}
    for name in ("ShaftPlantCurrent", "ShaftControllerCurrent"):
        folder = tmp_path_factory.mktemp(name)
        with zipfile.ZipFile(fmu_paths[name]) as z:
            z.extractall(folder)
        out[name] = (folder, read_model_description(str(fmu_paths[name])))
    return out


def _run(exe: Path, case: str, unzipped: dict[str, tuple[Path, Any]]) -> subprocess.CompletedProcess[str]:
    (a_dir, a), (b_dir, b) = unzipped["ShaftPlantCurrent"], unzipped["ShaftControllerCurrent"]
    vr_m = next(v.valueReference for v in a.modelVariables if v.name == "m")
    env = {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": "detect_leaks=0",   # the interpreter is never freed
           "UBSAN_OPTIONS": "print_stacktrace=1"}
    support = detect_host_support()
    if support.libpython is not None:       # the building runtime (Debian's has no numpy)
        env["MAGLEV_LIBPYTHON"] = str(support.libpython)
    return subprocess.run([str(exe), case, str(a_dir), a.coSimulation.modelIdentifier, a.guid, str(b_dir),
                           b.coSimulation.modelIdentifier, b.guid, str(vr_m)],
                          capture_output=True, text=True, env=env, timeout=600, check=False)


@pytest.mark.parametrize("case, checks", [("null", 40), ("state", 28), ("time", 20), ("guid", 3)])
def test_calls_the_standard_allows_to_fail_get_an_error_status(fmi_calls: Path, unzipped: dict[str, Any],
                                                               case: str, checks: int) -> None:
    done = _run(fmi_calls, case, unzipped)
    report = done.stdout + done.stderr[-4000:]
    assert done.returncode == 0, report
    assert "FAIL" not in done.stdout and "ERROR: AddressSanitizer" not in done.stderr, report
    assert done.stdout.count("\nok ") + done.stdout.startswith("ok ") >= checks, report
    assert "0 failed" in done.stdout


def test_two_threads_instantiate_two_fmus_first_at_once(fmi_calls: Path, unzipped: dict[str, Any]) -> None:
    """Before, each bridge had its own lock: two Py_InitializeFromConfig raced (SIGSEGV in 4
    of 5 runs).  Fresh processes, so no interpreter exists before the two calls."""
    for _ in range(5):
        done = _run(fmi_calls, "threads", unzipped)
        assert done.returncode == 0 and "ok threads/both instantiated" in done.stdout, (
            done.returncode, done.stdout, done.stderr[-4000:])


_PROMOTE_PROBE = """
import ctypes, importlib.util, json, os, sys
boot, bridge = sys.argv[1], sys.argv[2]
if bridge:
    ctypes.CDLL(bridge)                  # mapped, as when our loader has loaded it
# the FMU's own copy, imported under a dotted name: its functions only, no boot
spec = importlib.util.spec_from_file_location("probe.fmu_boot", boot)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
here = os.path.dirname(boot)
data = module.read_boot_data(here)
changed = []
real = sys.setdlopenflags
sys.setdlopenflags = lambda flags: (changed.append(flags), real(flags))[1]
before = sys.getdlopenflags()
module.promote_libpython(here, data["bridge_file"])
print(len(changed), sys.getdlopenflags() == before)
"""


@pytest.mark.parametrize("bridge_mapped", [True, False])
def test_the_boot_module_leaves_the_dlopen_flags_alone_under_our_bridge(
        unzipped: dict[str, Any], bridge_mapped: bool) -> None:
    """``sys.setdlopenflags`` is interpreter-wide: while one FMU's boot module had set
    ``RTLD_NOLOAD`` to promote libpython, a second FMU instantiated at once by another thread
    imported ``ctypes`` and its ``_ctypes`` extension failed (``ImportError: unknown dlopen()
    error``, 2 of 703 runs of the threads case).  Where the FMU's bridge is mapped the runtime
    is global already: no flag may change.  Without it (PythonFMU's binary) the promotion
    still runs and restores the flags."""
    folder, md = unzipped["ShaftPlantCurrent"]
    model = md.coSimulation.modelIdentifier
    boot = folder / "resources" / f"{(folder / 'resources' / 'slavemodule.txt').read_text().strip()}.py"
    bridge = folder / "binaries" / "linux64" / f"{model}.python.so"
    assert bridge.is_file() and boot.is_file()
    done = subprocess.run([sys.executable, "-c", _PROMOTE_PROBE, str(boot), str(bridge) if bridge_mapped else ""],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    changes, restored = done.stdout.split()
    assert restored == "True"
    assert (int(changes) == 0) if bridge_mapped else (int(changes) == 2), done.stdout


# ----------------------------------------------------------------------------- through FMPy
def test_the_model_descriptions_carry_the_ranges(fmu_paths: dict[str, Path]) -> None:
    expected = {"n_sub": (1, 10000), "discretization": (0, 1), "nu_reading": (0, 1), "harmonic": (0, 2),
                "contact_refinement": (1, 1000), "noise_seed": (0, 2**31 - 1), "sensor_dropout": (0, 5),
                "flux_prediction": (0, 1), "end_state": (0, 1)}
    seen = set()
    for name, path in fmu_paths.items():
        md = read_model_description(str(path))
        for v in md.modelVariables:
            if v.type in ("Integer", "Enumeration"):
                assert v.min is not None and v.max is not None, (name, v.name)
                if v.name in expected:
                    assert (int(v.min), int(v.max)) == expected[v.name], (name, v.name)
                    seen.add(v.name)
    assert seen == set(expected)


def _slave(fmu: Path, folder: Path) -> tuple[FMU2Slave, dict[str, Any]]:
    md = read_model_description(str(fmu))
    assert md.coSimulation is not None
    model = md.coSimulation.modelIdentifier
    unzip = folder / str(model)
    if not unzip.exists():
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unzip)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip), modelIdentifier=str(model), instanceName="s")
    # not FMPy's default callbacks: their logger goes through FMPy's process-wide proxy, whose
    # target an earlier test may have re-pointed (tests/fmu_helpers.py)
    slave.instantiate(callbacks=proxied_callbacks(lambda *message: None))
    return slave, {v.name: v for v in md.modelVariables}


@pytest.mark.parametrize("fmu, name, value", [
    ("ShaftControllerCurrent", "n_sub", 10001),
    ("ShaftControllerCurrent", "n_sub", 1661992959),        # 99999999999999999999 in 32 bits
    ("ShaftControllerCurrent", "n_sub", -2**31),             # 2**31 in 32 bits
    ("ShaftControllerVoltage", "n_sub", 0),
    ("ShaftControllerCurrent", "harmonic", 3),
    ("ShaftPlantCurrent", "contact_refinement", 100000),
    ("ShaftPlantVoltage", "noise_seed", -1),
])
def test_fmpy_values_outside_the_range_are_refused(fmu_paths: dict[str, Path], tmp_path: Path, fmu: str,
                                                   name: str, value: int) -> None:
    slave, var = _slave(fmu_paths[fmu], tmp_path)
    vr = var[name].valueReference
    try:
        with pytest.raises(FMICallException):
            slave.setInteger([vr], [value])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()                       # the start value was kept
        assert slave.getInteger([vr]) == [int(var[name].start)]
        slave.doStep(0.0, 1e-4)                             # raises on an error status
    finally:
        slave.freeInstance()


def _serialized(slave: FMU2Slave) -> bytes:
    return bytes(slave.serializeFMUState(slave.getFMUState()))


def test_fmpy_deserialized_states_are_checked(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    slave, var = _slave(fmu_paths["ShaftPlantCurrent"], tmp_path)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, 1e-4)
        data = _serialized(slave)
        assert data[:4] == b"MGS2" and struct.unpack("<d", data[16:24])[0] == 1e-4
        assert data[24:24 + 17] == b"ShaftPlantCurrent"
        payload = json.loads(data[HEADER:])
        for forged in ({"m": -1e308}, {**payload, "m": -1e308}, {**payload, "contact_refinement": 10**6}):
            with pytest.raises(FMICallException):
                slave.deSerializeFMUstate(data[:HEADER] + json.dumps(forged).encode())
        slave.doStep(1e-4, 1e-4)
        state = slave.deSerializeFMUstate(data)               # the genuine bytes restore
        slave.setFMUState(state)
        assert slave.getReal([var["m"].valueReference]) == [6.0]
        slave.doStep(1e-4, 1e-4)                              # from the bytes' point
        with pytest.raises(FMICallException):
            slave.doStep(1e-4, 1e-4)
        slave.freeFMUState(state)
    finally:
        slave.freeInstance()

