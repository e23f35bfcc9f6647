"""Our own native FMI wrapper (``orchestrator/fmu_build/native``, ``orchestrator/fmu_build/native_build.py``).

The built FMUs' ``binaries/linux64/<id>.so`` is our loader (no Python symbols) and
``<id>.python.so`` the bridge that runs the PythonFMU slave class.  Tested here, each case
failing with PythonFMU 0.7's binary:

* two of our FMUs through plain ``fmpy.simulate_fmu`` in one process, both orders, exit 0;
* a C host under ``env -i PATH=/usr/bin:/bin`` (Debian's ``python3`` first on ``PATH``);
* a Python exception gives ``fmi2Error`` (not ``fmi2Fatal``), logged with its traceback, and
  ``fmi2FreeInstance``/``fmi2Reset`` after it are safe;
* every forbidden transition of the FMI 2.0 state machine returns ``fmi2Error``;
* an FMU whose slave module cannot be imported says why with FMPy's default logging;
* the loader's search for a Python runtime (``MAGLEV_LIBPYTHON``, soname, recorded path only
  where it is safe) and its error when none is found;
* a process that used our FMUs exits 0, run after run (PythonFMU's exit abort).

A tiny stdlib-only slave (:data:`TINY_SOURCE`) is packaged like the project's FMUs
(PythonFMU's builder, then :func:`orchestrator.fmu_build.embedding.prepare_for_hosts`) for the cases that
need a slave that fails on request.  Subprocesses isolate anything that could crash or abort.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from orchestrator.fmu_build.embedding import prepare_for_hosts
from orchestrator.fmu_build.native_build import bridge_file_name, find_compiler

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or find_compiler() is None,
                                reason="the native wrapper is built on Linux with a C compiler")

C_HOST_SOURCE = Path(__file__).resolve().parents[1] / "c_host" / "fmu_host.c"
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

#: A slave that needs only the standard library: ``x`` integrates ``u``; ``fail`` = 1 makes
#: ``do_step`` raise, 2 makes it return False; ``error_status`` shows the constructor keyword.
TINY_SOURCE = '''\
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status


class TinyNative(Fmi2Slave):
    author = "test"

    def __init__(self, **kwargs):
        error_status = bool(kwargs.pop("fmi_error_status", False))
        super().__init__(**kwargs)
        self.x = 0.0
        self.u = 1.0
        self.fail = 0
        self.error_status = error_status
        self.label = "tiny"
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Integer("fail", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("error_status", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(String("label", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if self.fail == 1:
            raise RuntimeError("tiny: failure requested at t = %g" % current_time)
        if self.fail == 2:
            self.log("tiny: cannot step", Fmi2Status.error)
            return False
        self.log("tiny: step at %g" % current_time, Fmi2Status.ok)
        self.x += self.u * step_size
        return True
'''


def _package(raw: Path, dest: Path, model: str, script_stem: str) -> Path:
    """Run the project's post-processing of a PythonFMU archive (binary, entry module)."""
    with zipfile.ZipFile(raw) as zin:
        entries = {i.filename: zin.read(i) for i in zin.infolist() if not i.is_dir()}
    entries = prepare_for_hosts(entries, model, script_stem, model)
    with zipfile.ZipFile(dest, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            zout.writestr(name, entries[name])
    return dest


@pytest.fixture(scope="module")
def tiny_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny slave as an FMU built like ours."""
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("tiny")
    script = folder / "tiny_native.py"
    script.write_text(TINY_SOURCE)
    saved = list(sys.path)
    try:
        raw = FmuBuilder.build_FMU(script, dest=folder / "raw", canGetAndSetFMUstate=True,
                                   canSerializeFMUstate=True)
    finally:
        sys.path[:] = saved
        sys.modules.pop("tiny_native", None)
    return _package(Path(raw), folder / "TinyNative.fmu", "TinyNative", "tiny_native")


@pytest.fixture(scope="module")
def native_c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``tests/c_host/fmu_host.c`` compiled with the system C compiler."""
    exe = tmp_path_factory.mktemp("native_c_host") / "fmu_host"
    subprocess.run([str(find_compiler()), "-std=c99", "-O1", "-o", str(exe), str(C_HOST_SOURCE),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe


def _run_python(code: str, timeout: float = 300, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, check=False, env={**os.environ, **env})


# ----------------------------------------------------------------------------- the binaries
def test_binaries_are_ours_loader_has_no_python_symbol(fmu_paths: dict[str, Path],
                                                       tmp_path: Path) -> None:
    for model, fmu in fmu_paths.items():
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            loader = tmp_path / f"{model}.so"
            loader.write_bytes(z.read(f"binaries/linux64/{model}.so"))
        assert f"binaries/linux64/{bridge_file_name(model)}" in names
        # only the platform built and tested for (PythonFMU's untested win64 binary dropped)
        assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
        undefined = subprocess.run(["nm", "-D", "--undefined-only", str(loader)], check=True,
                                   capture_output=True, text=True).stdout
        assert "Py" not in undefined and "fmi2" not in undefined, undefined
        dynamic = subprocess.run(["readelf", "-d", str(loader)], check=True, capture_output=True,
                                 text=True).stdout
        assert "RUNPATH" not in dynamic and "RPATH" not in dynamic and "libpython" not in dynamic
        exported = subprocess.run(["nm", "-D", "--defined-only", str(loader)], check=True,
                                  capture_output=True, text=True).stdout
        for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2GetRealStatus", "fmi2SerializeFMUstate",
                   "fmi2GetDirectionalDerivative", "fmi2CancelStep"):
            assert f" T {fn}\n" in exported, fn


def test_without_a_compiler_the_build_keeps_pythonfmus_binary(monkeypatch: pytest.MonkeyPatch,
                                                              caplog: pytest.LogCaptureFixture) -> None:
    import orchestrator.fmu_build.native_build as nb
    from orchestrator.fmu_build.embedding import HostSupport

    monkeypatch.setattr(nb, "find_compiler", lambda: None)
    support = HostSupport(libpython=None, patchelf=None, site_dirs=(), python_version=(3, 11))
    entries = {"binaries/linux64/M.so": b"\x7fELF PythonFMU", "binaries/win64/M.dll": b"MZ",
               "resources/m.py": b"class M: pass\n"}
    with caplog.at_level("WARNING", logger="orchestrator.fmu_build.native_build"):
        assert nb.build_native_binaries("M", support) is None
        out = prepare_for_hosts(entries, "M", "m", "M", support)
    assert out["binaries/linux64/M.so"] == b"\x7fELF PythonFMU" and out["binaries/win64/M.dll"] == b"MZ"
    assert "binaries/linux64/M.python.so" not in out
    assert "no C compiler" in caplog.text and "keeps PythonFMU's native binary" in caplog.text


# ----------------------------------------------------------------------------- two FMUs
_SIMULATE = """
    import sys
    import fmpy
    for path in sys.argv[1:]:
        r = fmpy.simulate_fmu(path, stop_time=0.005, step_size=1e-4, output_interval=1e-4)
        assert abs(r["time"][-1] - 0.005) < 1e-12, r["time"][-1]
        print("done", path, len(r))
"""


@pytest.mark.parametrize("order", [("ShaftPlantCurrent", "ShaftControllerCurrent"),
                                   ("ShaftControllerCurrent", "ShaftPlantCurrent"),
                                   ("ShaftPlantVoltage", "ShaftControllerVoltage")])
def test_two_fmus_one_after_another_in_plain_fmpy(fmu_paths: dict[str, Path],
                                                  order: tuple[str, str]) -> None:
    """Each ``simulate_fmu`` extracts the FMU to a fresh folder and deletes it afterwards."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(_SIMULATE),
                           *(str(fmu_paths[m]) for m in order)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, (done.returncode, done.stdout[-3000:], done.stderr[-3000:])
    assert done.stdout.count("done ") == 2


# ----------------------------------------------------------------------------- C host
def _c_host_plan(fmu: Path, folder: Path, lines: list[str]) -> Path:
    from orchestrator.scenario import read_interface

    iface = read_interface(fmu)
    unzip = folder / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    plan = folder / "plan.txt"
    plan.write_text(f"fmu tiny {unzip} {iface.model_identifier} {iface.guid}\n" + "\n".join(lines)
                    + "\n")
    return plan


def test_c_host_with_a_stripped_environment(tiny_fmu: Path, native_c_host: Path,
                                            tmp_path: Path) -> None:
    """``env -i PATH=/usr/bin:/bin``: Debian's ``python3`` is first on PATH; the runtime must
    still take the standard library of the libpython it loaded (PythonFMU's: ``No module named
    '_struct'``).  Run a few times: the exit must be clean every time."""
    from orchestrator.scenario import read_interface

    vr = {n: v.value_reference for n, v in read_interface(tiny_fmu).variables.items()}
    plan = _c_host_plan(tiny_fmu, tmp_path, [f"real tiny {vr['u']} 2.5", f"record tiny {vr['x']}",
                                             "run 20 0.01"])
    for _ in range(3):
        done = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(native_c_host), str(plan)],
                              capture_output=True, text=True, timeout=300, check=False)
        assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
        rows = np.loadtxt([r for r in done.stdout.splitlines() if not r.startswith("#")],
                          delimiter=",", ndmin=2)
        assert rows.shape == (21, 2)
        np.testing.assert_allclose(rows[:, 1], 2.5 * rows[:, 0], rtol=0, atol=1e-12)
        assert "|3|" not in done.stderr and "|4|" not in done.stderr, done.stderr[-2000:]


def _with_loader(tiny_fmu: Path, folder: Path, *, libpython_soname: str | None = None,
                 recorded_libpython: str | None = None) -> tuple[Path, Path]:
    """The tiny FMU extracted into ``folder`` with a loader built with these libpython names
    (:func:`orchestrator.fmu_build.native_build.build_native_binaries`); returns (unzipdir, plan)."""
    from orchestrator.fmu_build.embedding import detect_host_support
    from orchestrator.fmu_build.native_build import build_native_binaries
    from orchestrator.scenario import read_interface

    binaries = build_native_binaries("TinyNative", detect_host_support(), libpython_soname=libpython_soname,
                                     recorded_libpython=recorded_libpython)
    assert binaries is not None
    vr = {n: v.value_reference for n, v in read_interface(tiny_fmu).variables.items()}
    plan = _c_host_plan(tiny_fmu, folder, [f"record tiny {vr['x']}", "run 3 0.1"])
    unzip = folder / "unzipped"
    for name, data in binaries.items():
        (unzip / name).write_bytes(data)
    return unzip, plan


def test_loader_runtime_search_and_safe_path(tiny_fmu: Path, native_c_host: Path,
                                             tmp_path: Path) -> None:
    """With a soname that does not exist, the loader falls back to the recorded path only if
    the file and its folders are safe; MAGLEV_LIBPYTHON comes first; if nothing is found the
    error says what to install or set, with loggingOn false."""
    from orchestrator.fmu_build.embedding import detect_host_support

    real = detect_host_support().libpython
    if real is None or str(real).startswith("/tmp/"):
        pytest.skip("needs the building interpreter's shared libpython outside /tmp")
    unsafe = tmp_path / "planted" / real.name        # under /tmp: world-writable parent
    unsafe.parent.mkdir()
    shutil.copyfile(real, unsafe)
    soname = "libpython3.99.so.1.0"

    def run(folder: str, recorded: str, **env: str) -> subprocess.CompletedProcess[str]:
        _, plan = _with_loader(tiny_fmu, tmp_path / folder, libpython_soname=soname,
                               recorded_libpython=recorded)
        return subprocess.run(["env", "-i", "PATH=/usr/bin:/bin",
                               *(f"{k}={v}" for k, v in env.items()), str(native_c_host), str(plan)],
                              capture_output=True, text=True, timeout=300, check=False)

    safe = run("safe", str(real))
    assert safe.returncode == 0, safe.stderr[-2000:]
    refused = run("unsafe", str(unsafe))
    assert refused.returncode == 4, refused.stderr[-2000:]
    assert "|1|" in refused.stderr and "writable by group or others" in refused.stderr
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    assert "|3|" in refused.stderr and f"no Python {version} runtime found" in refused.stderr
    assert "MAGLEV_LIBPYTHON" in refused.stderr and soname in refused.stderr
    chosen = run("chosen", str(unsafe), MAGLEV_LIBPYTHON=str(real))
    assert chosen.returncode == 0, chosen.stderr[-2000:]
    missing = run("missing", "", MAGLEV_LIBPYTHON="/nonexistent/libpython.so")
    assert missing.returncode == 4
    assert "MAGLEV_LIBPYTHON=/nonexistent/libpython.so" in missing.stderr


# ----------------------------------------------------------------------------- FMI calls
class Tiny:
    """One instance of the tiny FMU through FMPy, with a captured log."""

    def __init__(self, fmu: Path, unzipdir: Path, name: str = "tiny", logging_on: bool = False) -> None:
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmu_helpers import proxied_callbacks

        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        assert md.coSimulation is not None
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self._callbacks = proxied_callbacks(self._log)   # FMPy's proxy target is process-wide
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)

    def _log(self, env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def status(self, name: str, *args: Any) -> int:
        """Call an FMPy wrapper; the FMI status (FMPy raises above fmi2Warning)."""
        from fmpy.fmi1 import FMICallException

        try:
            getattr(self.fmu, name)(*args)
        except FMICallException as exc:
            return int(exc.status)
        return OK

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= ERROR]

    def initialize(self) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


@pytest.fixture()
def tiny(tiny_fmu: Path, tmp_path: Path) -> Iterator[Tiny]:
    with zipfile.ZipFile(tiny_fmu) as z:
        z.extractall(tmp_path / "tiny")
    inst = Tiny(tiny_fmu, tmp_path / "tiny")
    yield inst
    inst.fmu.freeInstance()


def test_the_slave_is_told_it_runs_under_the_wrapper(tiny: Tiny) -> None:
    tiny.initialize()
    assert tiny.fmu.getBoolean([tiny.vr["error_status"]]) == [True]


def test_python_exception_is_fmi2error_then_free_and_reset_are_safe(tiny: Tiny) -> None:
    tiny.initialize()
    assert tiny.status("doStep", 0.0, 0.1) == OK
    tiny.fmu.setInteger([tiny.vr["fail"]], [1])
    assert tiny.status("doStep", 0.1, 0.1) == ERROR                # not fmi2Fatal
    text = tiny.errors()[-1]
    assert "Traceback" in text and "RuntimeError: tiny: failure requested at t = 0.1" in text
    # the Error state: getters work, everything else is refused, nothing changes
    assert tiny.fmu.getReal([tiny.vr["x"]]) == pytest.approx([0.1])
    assert tiny.status("doStep", 0.2, 0.1) == ERROR
    assert tiny.status("setReal", [tiny.vr["u"]], [3.0]) == ERROR
    assert tiny.status("terminate") == ERROR
    assert "not allowed in state Error" in tiny.errors()[-1]
    # a getter that raises (unknown value reference) is fmi2Error too, and the state stays
    assert tiny.status("getReal", [12345]) == ERROR
    assert "KeyError" in tiny.errors()[-1]
    # fmi2Reset: back to Instantiated with a new Python instance
    assert tiny.status("reset") == OK
    tiny.initialize()
    assert tiny.fmu.getReal([tiny.vr["x"]]) == [0.0]
    assert tiny.status("doStep", 0.0, 0.5) == OK
    assert tiny.fmu.getReal([tiny.vr["x"]]) == [0.5]


def test_python_exception_then_free_in_a_fresh_process(tiny_fmu: Path) -> None:
    """Free right after the fmi2Error (PythonFMU: fmi2Fatal, then a double release in free)."""
    done = _run_python(f"""
        import fmpy, sys
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        md = fmpy.read_model_description({str(tiny_fmu)!r})
        unzip = fmpy.extract({str(tiny_fmu)!r})
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        for round in range(3):
            f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="TinyNative")
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            f.setInteger([vr["fail"]], [1])
            try:
                f.doStep(0.0, 0.1)
            except FMICallException as exc:
                print("status", exc.status)
            f.freeInstance()
        print("clean")
    """)
    assert done.returncode == 0, (done.returncode, done.stdout[-2000:], done.stderr[-2000:])
    assert done.stdout.count("status 3") == 3 and "clean" in done.stdout
    assert "RuntimeError: tiny: failure requested" in done.stdout   # FMPy prints the log


def test_forbidden_transitions_return_fmi2error_and_change_nothing(tiny: Tiny) -> None:
    """FMI 2.0 section 4.2.4, co-simulation."""
    x = [tiny.vr["x"]]
    # Instantiated
    assert tiny.status("doStep", 0.0, 0.1) == ERROR
    assert tiny.status("exitInitializationMode") == ERROR
    assert tiny.status("terminate") == ERROR
    assert tiny.status("getReal", x) == ERROR
    tiny.fmu.setupExperiment(startTime=0.0)
    tiny.fmu.enterInitializationMode()
    # Initialization Mode
    assert tiny.status("setupExperiment", None, 0.0) == ERROR
    assert tiny.status("enterInitializationMode") == ERROR
    assert tiny.status("doStep", 0.0, 0.1) == ERROR
    assert tiny.status("terminate") == ERROR
    tiny.fmu.exitInitializationMode()
    # slave initialized
    assert tiny.status("setupExperiment", None, 0.0) == ERROR
    assert tiny.status("enterInitializationMode") == ERROR
    assert tiny.status("exitInitializationMode") == ERROR
    assert tiny.status("doStep", 0.0, 0.25) == OK                # the first step: at the start time
    assert tiny.status("doStep", 0.5, 0.25) == ERROR              # not 0.25 + 0 ...
    assert tiny.status("doStep", 0.0, 0.25) == ERROR              # ... nor a step back
    assert "is not the end of the previous step" in tiny.errors()[-1]
    assert tiny.fmu.getReal(x) == [0.25]                          # nothing changed
    assert tiny.status("doStep", 0.25 + 1e-12, 0.25) == OK        # within the tolerance
    # an FMU state restored: the next step starts at its point
    state = tiny.fmu.getFMUstate()
    assert tiny.status("doStep", 0.5, 0.25) == OK
    tiny.fmu.setFMUstate(state)
    assert tiny.fmu.getReal(x) == pytest.approx([0.5])
    assert tiny.status("doStep", 0.5, 0.25) == OK
    blob = tiny.fmu.serializeFMUstate(state)
    copy = tiny.fmu.deSerializeFMUstate(blob)
    tiny.fmu.setFMUstate(copy)
    assert tiny.fmu.getReal(x) == pytest.approx([0.5])
    assert tiny.status("doStep", 0.75, 0.25) == ERROR             # the bytes carry their point, 0.5
    assert tiny.status("doStep", 0.5, 0.25) == OK
    tiny.fmu.freeFMUstate(copy)
    tiny.fmu.freeFMUstate(state)
    # unsupported functions are errors, not crashes
    assert tiny.status("getRealOutputDerivatives", x, [1]) == ERROR
    # do_step returned False: fmi2Discard and FMI 2.0's StepFailed state; FMPy's questions get
    # answers, but inputs and steps are refused until an FMU state is restored
    good = tiny.fmu.getFMUstate()
    tiny.fmu.setInteger([tiny.vr["fail"]], [2])
    assert tiny.status("doStep", 0.75, 0.25) == DISCARD
    assert "tiny: cannot step" in tiny.errors()[-1]
    assert tiny.fmu.getBooleanStatus(3) in (True, 1)             # fmi2Terminated
    assert tiny.fmu.getRealStatus(2) == pytest.approx(0.75)       # fmi2LastSuccessfulTime
    assert tiny.status("doStep", 0.75, 0.25) == ERROR             # StepFailed: no step
    assert tiny.status("setInteger", [tiny.vr["fail"]], [0]) == ERROR   # nor inputs
    tiny.fmu.setFMUstate(good)                                    # back to StepComplete at 0.75
    tiny.fmu.freeFMUstate(good)
    assert tiny.status("doStep", 0.75, 0.25) == OK
    assert tiny.fmu.getBooleanStatus(3) in (False, 0)
    assert tiny.fmu.getReal(x) == pytest.approx([1.0])           # 0.75 restored, one step
    tiny.fmu.terminate()
    # Terminated
    assert tiny.status("terminate") == ERROR
    assert tiny.status("doStep", 1.0, 0.25) == ERROR
    assert tiny.status("setReal", [tiny.vr["u"]], [2.0]) == ERROR
    assert tiny.fmu.getReal(x) == pytest.approx([1.0])            # getters still allowed
    assert all("not allowed in state" in e or "previous step" in e or "cannot step" in e
               or "not supported" in e
               for e in tiny.errors()), tiny.errors()


def test_log_forwarding_follows_logging_on(tiny_fmu: Path, tmp_path: Path) -> None:
    with zipfile.ZipFile(tiny_fmu) as z:
        z.extractall(tmp_path / "u")
    quiet, chatty = Tiny(tiny_fmu, tmp_path / "u", "quiet"), Tiny(tiny_fmu, tmp_path / "u", "chatty", True)
    for inst in (quiet, chatty):
        inst.initialize()
        inst.fmu.doStep(0.0, 0.1)
        inst.fmu.setString([inst.vr["label"]], ["100% sure"])
        assert inst.fmu.getString([inst.vr["label"]]) == [b"100% sure"]
    assert [m for m in quiet.messages] == []
    assert (OK, "tiny: step at 0") in chatty.messages
    chatty.fmu.setDebugLogging(False, [])
    chatty.fmu.doStep(0.1, 0.1)
    assert not any("step at 0.1" in m for _, m in chatty.messages)
    for inst in (quiet, chatty):
        inst.fmu.freeInstance()


# ----------------------------------------------------------------------------- failed import
def test_import_error_is_logged_with_default_fmpy_logging(tiny_fmu: Path, tmp_path: Path) -> None:
    """The slave module imports a package that is not installed: FMPy with
    ``debug_logging=False`` prints the reason (status error) and what to do."""
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(tiny_fmu) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "resources/slavemodule.txt":
                data = b"tiny_broken"
            zout.writestr(item, data)
        zout.writestr("resources/tiny_broken.py", "import maglev_no_such_package_for_test\n")
    done = _run_python(f"""
        import fmpy
        try:
            fmpy.simulate_fmu({str(broken)!r}, stop_time=0.1, debug_logging=False)
        except Exception as exc:
            print("raised:", exc)
    """)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "[ERROR]" in done.stdout, done.stdout
    assert "No module named 'maglev_no_such_package_for_test'" in done.stdout
    assert "pip install maglev_no_such_package_for_test" in done.stdout
    assert "raised: Failed to instantiate" in done.stdout


# ----------------------------------------------------------------------------- exit
_ONE_RUN = """
    import sys, fmpy, numpy as np
    path, out = sys.argv[1], sys.argv[2]
    md = fmpy.read_model_description(path)
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    r = fmpy.simulate_fmu(path, stop_time=0.05, step_size=1e-4, output_interval=1e-4,
                          start_values={"Y_mv": -1e-4, "Y_mh": -1e-4}, output=names)
    fmpy.util.write_csv(out, r)
    back = fmpy.util.read_csv(out)
    assert len(back) == len(r) == 501, len(back)
"""


@pytest.mark.slow
def test_host_process_exits_cleanly_every_time(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """The exit-time abort as reported (PythonFMU: ``corrupted double-linked list``, status 134, in
    some of the runs): one simulate_fmu of the current controller, CSV written and read."""
    fmu = fmu_paths["ShaftControllerCurrent"]
    codes = []
    for i in range(20):
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(_ONE_RUN), str(fmu),
                               str(tmp_path / f"r{i}.csv")], capture_output=True, text=True,
                              timeout=300, check=False)
        codes.append(done.returncode)
        assert done.returncode == 0, (i, done.returncode, done.stderr[-2000:])
    assert codes == [0] * 20
