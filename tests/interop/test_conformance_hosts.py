"""Conformance suite: every FMU through every FMI host that installs from PyPI or Debian in CI's
time (and OMSimulator where it is installed), and the closed loops ``fig2-mean``, ``fig2-quasi``
(a non-default Enumeration: OMSimulator only; Ecos and libcosim refuse it) and ``fig2-pid`` from
our SSP export in libcosim, Ecos and OMSimulator.

Hosts, each run in a subprocess of its own (its exit status is checked):

* ``fmpy``: FMPy's ``FMU2Slave`` (FMI 2.0 calls one by one);
* ``fmuloader``: ``fmuloader.fmi2.Fmi2Slave``;
* ``libcosim``: DNV's libcosim through ``libcosimpy`` (a local slave in a fixed-step execution);
* ``ecos``, ``ecos-proxy``: Ecos through ``ecospy``, the FMU in-process and out of process
  behind Ecos's ``proxyfmu`` server (a C++ program: a C host);
* ``c-host``: ``tests/c_host/fmu_host.c``, a C host without any FMI library;
* ``ecos-cli``: Ecos's command line ``ecos simulate`` (C++), from the ecospy wheel;
* ``omsimulator``, ``omsimulator-cli``: OpenModelica's OMSimulator 3.0.0, its Python API
  (ctypes on ``libOMSimulator.so``) and its command line (C++), where it is installed
  (``$OMSIMULATOR_HOME``, default ``~/.cache/maglev-shaft-fmi/omsimulator-3.0.0``; built from
  its sources as docs/importing.md section 8 says).  Without it these tests are skipped with
  that reason: OMSimulator has no package on PyPI or Debian that installs here.

The C hosts (``c-host``, ``ecos-cli``, and the ``proxyfmu`` process of ``ecos-proxy``) run
with a stripped environment, ``env -i PATH=/usr/bin:/bin``: what a desktop tool started from a
menu sees, where the first ``python3`` on ``PATH`` is Debian's, not the FMU's runtime.  The
Python hosts are started the same way, by the absolute path of this interpreter.

The Python hosts run the default build (``fmu_paths``): it takes numpy and numba from the
host's interpreter, which has them.  The C hosts run the build meant for hosts without such an
interpreter, ``orchestrate build --portable`` (the FMU carries numpy, numba and llvmlite): a
C host has no Python packages of its own, and the default build refuses to start there with a
message that names ``--portable``.

Each host: instantiate, start values (plant ``Y_0 = -1e-4``, controller inputs
``Y_mv = Y_mh = -1e-4``), set up, enter Initialization Mode, read every Real output there
(where the host's API can), exit, 0.05 s of steps of 0.1 ms, terminate, free, exit status 0.
FMI 2.0 (section 4.2.4, *Initialization Mode*): "equations are active to determine all
outputs", and outputs may be retrieved there; since no time passes and no input changes
before ``fmi2ExitInitializationMode``, an output read in Initialization Mode must equal the
value read just after it.

The FMUs run as shipped: their compiled kernels load from the cache inside each FMU
(``maglev_shaft._jit``), so every fresh process starts without compiling.

Run: ``python -m pytest tests/interop/test_conformance_hosts.py``.  Needs ``ecospy`` and
``fmuloader`` (test extra), Debian's ``libtbb12`` (for Ecos) and a C compiler.
"""
from __future__ import annotations

import csv
import json
import os
import stat
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from orchestrator.master import RunResult, run_scenario
from orchestrator.scenario import Scenario, load_scenario, read_interface

HOSTS_SCRIPT = Path(__file__).resolve().parents[1] / "c_host" / "python_hosts.py"
MODELS = ("ShaftPlantCurrent", "ShaftPlantVoltage", "ShaftControllerCurrent", "ShaftControllerVoltage")
#: Real start values per model: parameters of the plants, inputs of the controllers.
START: dict[str, dict[str, float]] = {
    "ShaftPlantCurrent": {"Y_0": -1e-4},
    "ShaftPlantVoltage": {"Y_0": -1e-4},
    "ShaftControllerCurrent": {"Y_mv": -1e-4, "Y_mh": -1e-4},
    "ShaftControllerVoltage": {"Y_mv": -1e-4, "Y_mh": -1e-4},
}
STEP, N_STEPS = 1e-4, 500                     # 0.05 s
PYTHON_HOSTS = ("fmpy", "fmuloader", "libcosim", "ecos", "ecos-proxy", "omsimulator")
#: Hosts that load the FMU into a process without a Python of its own: they get the portable build.
C_HOSTS = ("c-host", "ecos-proxy", "ecos-cli")
#: Hosts whose API reads outputs between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
READS_IN_INIT = ("fmpy", "fmuloader", "c-host")
STRIPPED = {"PATH": "/usr/bin:/bin"}
TIMEOUT = 600
#: Ecos 0.7.2's proxy client (``proxy_slave::get_real`` in ``libecosc.so``) reads the reply of
#: one get call into a 512-byte buffer, once; ``proxyfmu`` answers N Reals with 8 N + 19 bytes,
#: so past 61 Reals the reply is cut, its rest is taken as the reply to the next call and every
#: value read from then on is zero or garbage, or the client segfaults
#: (``test_ecos_proxy_client_loses_replies_over_61_reals``).  Ecos fetches every Real read so
#: far in one call per step, so ``ecos-proxy`` reads the outputs in runs of at most this many.
ECOS_PROXY_MAX_REALS = 61


@dataclass
class HostRun:
    """One host process: its exit status, stderr and what it reported."""

    returncode: int
    stderr: str
    result: dict[str, Any] | None   # {"init", "after_init", "final", "time", "freed", ...}
    #: ecos-proxy: a ``proxyfmu`` of the run was still alive when the host process had ended
    proxy_alive: bool = False

    def why(self) -> str:
        return f"exit status {self.returncode}; stderr: ...{self.stderr[-1500:]}"


def _env(home: Path) -> dict[str, str]:
    return {**STRIPPED, "HOME": str(home)}


def omsimulator_home() -> Path:
    """The OMSimulator 3.0.0 installation (``$OMSIMULATOR_HOME``, default
    ``~/.cache/maglev-shaft-fmi/omsimulator-3.0.0``), or skip with the reason."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    home = Path(os.environ.get("OMSIMULATOR_HOME") or cache / "maglev-shaft-fmi" / "omsimulator-3.0.0")
    if not (home / "bin" / "OMSimulator").is_file() or not any(home.glob("lib*/**/OMSimulator/__init__.py")):
        pytest.skip(f"OMSimulator 3.0.0 is not installed at {home} (set OMSIMULATOR_HOME; build it from its "
                    "sources as docs/importing.md section 8 says)")
    return home


def _ecospy_binaries() -> Path:
    """ecospy's ``binaries`` folder, with the run bit set (the 0.7.2 wheel ships them without)."""
    ecospy = pytest.importorskip("ecospy", reason="ecospy is in the test extra")
    folder = Path(ecospy.__file__).resolve().parent / "binaries"
    for name in ("ecos", "proxyfmu"):
        exe = folder / name
        if exe.is_file() and not os.access(exe, os.X_OK):
            exe.chmod(exe.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return folder


def _exports_model_exchange(fmu: Path, model: str) -> bool:
    with zipfile.ZipFile(fmu) as z:
        return b"fmi2EnterEventMode" in z.read(f"binaries/linux64/{model}.so")


def _real_outputs(fmu: Path) -> list[str]:
    return [v.name for v in read_interface(fmu).variables.values() if v.causality == "output" and v.kind == "float"]


def _run_ecos_proxy(fmu: Path, model: str, home: Path, chunk: int = ECOS_PROXY_MAX_REALS) -> HostRun:
    """``ecos-proxy``: one host process per run of at most ``chunk`` Real outputs (see
    ``ECOS_PROXY_MAX_REALS``), each with its own ``proxyfmu`` and folder; the results merged.  A
    run that fails fails the whole (result ``None``, the first non-zero exit status)."""
    names = _real_outputs(fmu)
    runs = [_run_python_host("ecos-proxy", fmu, model, home / f"outputs-{i}", outputs=names[i:i + chunk])
            for i in range(0, len(names), chunk)]
    status = next((r.returncode for r in runs if r.returncode != 0), 0)
    stderr = "".join(f"\n[run {i}: outputs {i * chunk}..] {r.stderr}" for i, r in enumerate(runs))
    if any(r.result is None for r in runs):
        return HostRun(status, stderr, None, any(r.proxy_alive for r in runs))
    results = [r.result for r in runs if r.result is not None]
    merged = {**results[0], **{when: {k: v for r in results for k, v in r[when].items()}
                               for when in ("after_init", "final")}}
    merged["freed"] = all(r["freed"] for r in results)
    merged["time"] = min(r["time"] for r in results)
    return HostRun(status, stderr, merged, any(r.proxy_alive for r in runs))


def _run_python_host(host: str, fmu: Path, model: str, home: Path,
                     start: dict[str, float] | None = None, outputs: list[str] | None = None) -> HostRun:
    """One ``python_hosts.py fmu`` process in folder ``home`` (created), reading the Real
    ``outputs`` (default all)."""
    home.mkdir(parents=True, exist_ok=True)
    if host == "fmuloader":
        pytest.importorskip("fmuloader", reason="fmuloader is in the test extra")
        # fmuloader 0.1.2rc0 binds every FMI 2.0 Model Exchange function at load; FMI 2.0
        # (section 2.3) asks them only of Model Exchange FMUs, our loader exports stubs
        assert _exports_model_exchange(fmu, model), "the binary lacks the Model Exchange stubs"
    if host == "libcosim":
        pytest.importorskip("libcosimpy", reason="libcosimpy is in the test extra")
    if host.startswith("ecos"):
        _ecospy_binaries()
    env = _env(home)
    if host == "omsimulator":
        env["OMSIMULATOR_HOME"] = str(omsimulator_home())
    done = subprocess.run([sys.executable, str(HOSTS_SCRIPT), "fmu", host, str(fmu), repr(STEP), str(N_STEPS),
                           json.dumps(START[model] if start is None else start),
                           *([] if outputs is None else [json.dumps(outputs)])], capture_output=True, text=True,
                          env=env, cwd=home, timeout=TIMEOUT, check=False)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
    result = json.loads(lines[-1][len("RESULT "):]) if lines else None
    if host != "ecos-proxy":
        return HostRun(done.returncode, done.stderr, result)
    report, alive = _proxy_report(home)
    return HostRun(done.returncode, done.stderr + report, result, alive)


def _proxy_report(home: Path) -> tuple[str, bool]:
    """The log of Ecos's ``proxyfmu`` process (``<home>/logs/*.txt``: the last call it served),
    and whether a ``proxyfmu`` of this run was still alive after the host process ended (found
    by its working folder ``home``; ended here by its process id, and named in the report)."""
    report = "".join(f"\n[{log.name}] {log.read_text(errors='replace')}" for log in sorted(home.glob("logs/*.txt")))
    alive, folder = False, home.resolve()
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if proc.joinpath("comm").read_text().strip() == "proxyfmu" and proc.joinpath("cwd").resolve() == folder:
                os.kill(int(proc.name), 9)
                alive = True
                report += f"\nproxyfmu (pid {proc.name}) was still running after the host process ended: killed"
        except (OSError, ValueError):
            continue
    return report, alive


def _run_c_host(exe: Path, fmu: Path, model: str, home: Path) -> HostRun:
    iface = read_interface(fmu)
    unzip = home / "unzip"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    outputs = [v for v in iface.variables.values() if v.causality == "output" and v.kind == "float"]
    lines = [f"fmu instance {unzip} {iface.model_identifier} {iface.guid}"]
    lines += [f"real instance {iface.variables[k].value_reference} {v!r}" for k, v in START[model].items()]
    for v in outputs:
        lines += [f"initrecord instance {v.value_reference}", f"record instance {v.value_reference}"]
    lines.append(f"run {N_STEPS} {STEP!r}")
    plan = home / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env=dict(STRIPPED),
                          cwd=home, timeout=TIMEOUT, check=False)
    out = done.stdout.splitlines()
    init_lines = [ln.split(",") for ln in out if ln.startswith("#init,")]
    rows = [ln for ln in out if ln and not ln.startswith("#")]
    if "#freed" not in out or len(rows) != N_STEPS + 1:
        return HostRun(done.returncode, done.stderr, None)
    names = {v.value_reference: v.name for v in outputs}
    first, last = ([float(x) for x in rows[i].split(",")] for i in (0, -1))
    return HostRun(done.returncode, done.stderr, {
        "host": "c-host", "init": {names[int(vr)]: float(x) for _, _, vr, x in init_lines},
        "after_init": {v.name: first[j + 1] for j, v in enumerate(outputs)},
        "final": {v.name: last[j + 1] for j, v in enumerate(outputs)}, "time": last[0], "freed": True})


@pytest.fixture(scope="module")
def portable_fmus(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``get() -> {model: path}`` of the four FMUs built with ``--portable`` (built at the first
    call: about 45 s on two cores)."""
    built: dict[str, Path] = {}

    def get() -> dict[str, Path]:
        if not built:
            from orchestrator.fmu_build.build import build_fmus

            out = tmp_path_factory.mktemp("fmu_portable_all")
            build_fmus(out, list(MODELS), portable=True)
            built.update({p.stem: p for p in out.glob("*.fmu")})
        return built

    return get


@pytest.fixture(scope="module")
def host_runs(fmu_paths: dict[str, Path], portable_fmus: Any, request: pytest.FixtureRequest,
              tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``run(host, model) -> HostRun``, each pair run once per module (the C host is compiled
    only when asked for, so that a machine without a compiler still runs the other hosts)."""
    cache: dict[tuple[str, str], HostRun] = {}

    def run(host: str, model: str) -> HostRun:
        if (host, model) not in cache:
            home = tmp_path_factory.mktemp(f"{host}-{model}")
            fmu = portable_fmus()[model] if host in C_HOSTS else fmu_paths[model]
            cache[host, model] = (_run_c_host(request.getfixturevalue("c_host"), fmu, model, home)
                                  if host == "c-host"
                                  else _run_ecos_proxy(fmu, model, home) if host == "ecos-proxy"
                                  else _run_python_host(host, fmu, model, home))
        return cache[host, model]

    return run


ALL_HOSTS = (*PYTHON_HOSTS, "c-host")


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("host", ALL_HOSTS)
def test_host_runs_the_fmu_and_exits_cleanly(host_runs: Any, host: str, model: str) -> None:
    """Instantiate, start values, initialize, 0.05 s of steps, terminate, free: every call
    succeeds (a host raises or stops at the first failing status) and the process exits with
    status 0, which rules out aborts at exit and, for the C hosts, an embedded
    runtime that cannot start under a stripped ``PATH`` (item 3)."""
    run = host_runs(host, model)
    assert run.result is not None, f"{host} did not complete the FMU's life cycle: {run.why()}"
    assert run.result["freed"] and run.result["time"] == pytest.approx(N_STEPS * STEP, rel=1e-12)
    assert run.returncode == 0, f"{host} completed the life cycle, but {run.why()}"


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("host", READS_IN_INIT)
def test_outputs_are_computed_in_initialization_mode(host_runs: Any, host: str, model: str) -> None:
    """Every Real output read between ``fmi2EnterInitializationMode`` and
    ``fmi2ExitInitializationMode`` equals the value read right after, and the
    start values show in them (the plant's ``Y_mv`` is ``Y_0``).

    Only hosts whose API reaches Initialization Mode are listed: libcosim and Ecos do
    initialization inside one call (``simulate_until``, ``init``); Ecos reads outputs there to
    feed connected inputs, which the closed loop below exercises."""
    run = host_runs(host, model)
    if run.result is None:
        pytest.fail(f"{host} did not complete the FMU's life cycle: {run.why()}")
    init, after = run.result["init"], run.result["after_init"]
    assert set(init) == set(after)
    different = {k: (init[k], after[k]) for k in after if not np.isclose(init[k], after[k], rtol=1e-12, atol=1e-18)}
    assert not different, f"outputs (in initialization mode, after it) differ: {different}"
    assert any(v != 0.0 for v in after.values()), "all outputs zero: the check would show nothing"
    if "Y_mv" in after:
        assert after["Y_mv"] == pytest.approx(START[model]["Y_0"], rel=1e-12)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("host", [h for h in ALL_HOSTS if h != "fmpy"])
def test_host_agrees_with_fmpy(host_runs: Any, host: str, model: str) -> None:
    """The outputs after initialization and after 0.05 s equal FMPy's (same start values)."""
    run, ref = host_runs(host, model), host_runs("fmpy", model)
    if ref.result is None:
        pytest.skip(f"no FMPy reference: {ref.why()}")
    if run.result is None:
        pytest.fail(f"{host} did not complete the FMU's life cycle: {run.why()}")
    for when in ("after_init", "final"):
        theirs, ours = run.result[when], ref.result[when]
        assert set(theirs) == set(ours)
        for name in ours:
            np.testing.assert_allclose(theirs[name], ours[name], rtol=1e-12, atol=1e-18,
                                       err_msg=f"{host} {model} {when} {name}")
    moving = [k for k in ref.result["final"] if ref.result["final"][k] != ref.result["after_init"][k]]
    assert moving, "nothing changed in 0.05 s: the comparison would show nothing"


def test_ecos_proxy_client_loses_replies_over_61_reals(host_runs: Any, portable_fmus: Any, tmp_path: Path) -> None:
    """Why ``ecos-proxy`` reads at most ``ECOS_PROXY_MAX_REALS`` outputs per process: the first 62
    Real outputs of the portable ``ShaftControllerVoltage`` (it has 68) read in one process through
    Ecos 0.7.2's proxy do not come back as FMPy's after the steps (the host process segfaults,
    or exits 0 with zeros), while each of them read alone after initialization, through the same
    ``proxyfmu``, does; in runs of 61 the FMU agrees with FMPy (``test_host_agrees_with_fmpy``).
    If this test fails, Ecos reads such replies whole and the limit can go."""
    model = "ShaftControllerVoltage"
    ref = host_runs("fmpy", model)
    if ref.result is None:
        pytest.skip(f"no FMPy reference: {ref.why()}")
    fmu = portable_fmus()[model]
    names = _real_outputs(fmu)[:ECOS_PROXY_MAX_REALS + 1]
    assert len(names) == ECOS_PROXY_MAX_REALS + 1
    run = _run_python_host("ecos-proxy", fmu, model, tmp_path, outputs=names)
    if run.result is None:
        assert run.returncode != 0, f"no result, yet {run.why()}"
        return
    after, final, want = run.result["after_init"], run.result["final"], ref.result
    assert all(np.isclose(after[k], want["after_init"][k], rtol=1e-12, atol=1e-18) for k in names), \
        "values read one at a time after initialization differ from FMPy's"
    assert any(not np.isclose(final[k], want["final"][k], rtol=1e-12, atol=1e-18) for k in names), \
        f"{len(names)} Reals per step came back right through Ecos's proxy: ECOS_PROXY_MAX_REALS can go"


@pytest.mark.parametrize("model", MODELS)
def test_ecos_command_line_runs_the_fmu(portable_fmus: Any, tmp_path: Path, model: str) -> None:
    """``ecos simulate --path X.fmu`` (C++, from the ecospy wheel; the portable build) in a stripped environment:
    0.05 s of steps, a complete CSV, exit status 0.  The command line cannot set start values
    of a bare FMU nor print outputs in Initialization Mode; it runs the FMU as dropped in."""
    exe = _ecospy_binaries() / "ecos"
    done = subprocess.run([str(exe), "simulate", "--path", str(portable_fmus()[model]), "--stepSize", repr(STEP),
                           "--stopTime", repr(N_STEPS * STEP), "-l", "warn"], capture_output=True, text=True,
                          env={**STRIPPED, "HOME": str(tmp_path)}, cwd=tmp_path,
                          timeout=TIMEOUT, check=False)
    assert done.returncode == 0, f"exit status {done.returncode}: ...{(done.stdout + done.stderr)[-1500:]}"
    with (tmp_path / f"{model}.csv").open() as f:
        rows = list(csv.reader(f))
    assert [c.strip() for c in rows[0][:2]] == ["iterations", "time"]
    assert float(rows[-1][1]) == pytest.approx(N_STEPS * STEP - STEP, rel=1e-9)  # the row before the last step


def _omsimulator_cli(target: Path, home: Path, *options: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    """``OMSimulator [options] --resultFile=out.csv --tempDir=... TARGET`` under ``env -i``."""
    exe = omsimulator_home() / "bin" / "OMSimulator"
    result = home / "out.csv"
    done = subprocess.run([str(exe), *options, f"--resultFile={result}", f"--tempDir={home / 'oms_tmp'}",
                           str(target)], capture_output=True, text=True, env={**STRIPPED, "HOME": str(home)},
                          cwd=home, timeout=TIMEOUT, check=False)
    return done, result


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        rows = list(csv.reader(f))
    head = [c.strip() for c in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    return {name: data[:, j] for j, name in enumerate(head)}


@pytest.mark.parametrize("model", MODELS)
def test_omsimulator_command_line_runs_the_fmu(portable_fmus: Any, fmu_paths: dict[str, Path], tmp_path: Path,
                                               model: str) -> None:
    """``OMSimulator X.fmu`` (the portable build, ``env -i PATH=/usr/bin:/bin``): 0.05 s of steps
    of 0.1 ms, exit status 0, and the outputs at the end equal FMPy's run of the FMU with its
    default start values (the command line sets none)."""
    done, result = _omsimulator_cli(portable_fmus()[model], tmp_path, f"--stopTime={N_STEPS * STEP!r}",
                                    f"--stepSize={STEP!r}")
    assert done.returncode == 0 and result.is_file(), \
        f"exit status {done.returncode}: ...{(done.stdout + done.stderr)[-1500:]}"
    cols = _csv_columns(result)
    (tmp_path / "fmpy").mkdir()
    ref = _run_python_host("fmpy", fmu_paths[model], model, tmp_path / "fmpy", start={})
    assert ref.result is not None, ref.why()
    k = int(np.argmin(np.abs(cols["time"] - N_STEPS * STEP)))
    assert cols["time"][k] == pytest.approx(N_STEPS * STEP, rel=1e-9)
    compared = 0
    for name, value in ref.result["final"].items():
        # OMSimulator 3.0.0 names a lone FMU's columns plainly ("Y"), a system's by path (".Y")
        column = next((c for c in cols if c == name or c.endswith(f".{name}")), None)
        if column is None:
            continue
        # its CSV carries 12 significant digits: half a unit of the 12th is up to 5e-12 relative
        np.testing.assert_allclose(cols[column][k], value, rtol=1e-11, atol=1e-18, err_msg=f"{model} {name}")
        compared += 1
    assert compared >= 5, f"too few outputs in OMSimulator's result: {list(cols)[:10]}"


# ----------------------------------------------------------------------------- SSP: closed loop
@pytest.fixture(scope="module")
def fig2(master_runs: Any) -> tuple[Scenario, RunResult]:
    return master_runs("fig2-mean")


def test_ssp_export_has_one_named_parameter_set(fig2: tuple[Scenario, RunResult], tmp_path: Path) -> None:
    """Every component's inline set carries the scenario's name, so importers that group sets by
    name (Ecos, libcosim) get one set with all start values; read as Ecos's ``ssp.cpp`` does."""
    from orchestrator.ssp import SSD_NAMESPACES, export_ssp, parameter_set_name

    scenario, _ = fig2
    ssp = export_ssp(scenario, tmp_path / "fig2.ssp")
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = SSD_NAMESPACES
    sets: dict[str, dict[str, str]] = {}
    for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", ns):
        for pset in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", ns):
            for p in pset.findall("ssv:Parameters/ssv:Parameter", ns):
                sets.setdefault(pset.get("name", ""), {})[f"{comp.get('name')}.{p.get('name')}"] = "set"
    assert list(sets) == [parameter_set_name(scenario)] == [scenario.name]
    expected = {f"{inst.name}.{name}" for inst in scenario.instances for name in inst.parameters}
    expected.add("controller.trajectory_preset")    # the trajectory for hosts without String values
    assert set(sets[scenario.name]) == expected and len(expected) > 2
    assert root.find("ssd:System/ssd:ParameterBindings", ns) is None  # no second, overriding copy


@pytest.fixture(scope="module")
def master_runs(fmu_dir: Path) -> Any:
    """``get(name) -> (scenario, our master's run)``, each scenario run once per module."""
    runs: dict[str, tuple[Scenario, RunResult]] = {}

    def get(name: str) -> tuple[Scenario, RunResult]:
        if name not in runs:
            scenario = load_scenario(name, fmu_dir)
            runs[name] = scenario, run_scenario(scenario)
        return runs[name]

    return get


#: A host's own time arithmetic (OMSimulator accumulates ``t += h``; its communication points
#: differ from ``k h`` by up to a few 1e-19 s) perturbs a run at rounding level, about 1e-18 m.
#: A stable loop keeps that at 1e-18 m; a loop that amplifies it (fig2-pid: the PID at its
#: hover bias cannot follow the 200 um moves, touches down at 27.9 ms and turns a 1e-19 m change of Y_0 into 7e-5 m by
#: 0.1 s, in our own master) cannot be compared sample by sample to the end.  The samples
#: compared are those where our master itself is reproducible: where a second run with Y_0
#: changed by 1e-19 m stays within 1e-12 m of the first, 1000 times below the test's 1e-9 m.
ROUNDING_PERTURBATION = 1e-19     # m, added to the plant's Y_0
REPRODUCIBLE = 1e-12              # m


@pytest.fixture(scope="module")
def reproducible_samples(master_runs: Any, fmu_dir: Path) -> Any:
    """``get(name) -> K0``: samples ``0 .. K0 - 1`` of our master's run of ``name`` move by less
    than :data:`REPRODUCIBLE` when Y_0 moves by :data:`ROUNDING_PERTURBATION`."""
    cache: dict[str, int] = {}

    def get(name: str) -> int:
        if name not in cache:
            scenario, ours = master_runs(name)
            plant = next(i for i in scenario.instances if "Y_0" in i.parameters)
            y0 = float(plant.parameters["Y_0"]) + ROUNDING_PERTURBATION
            other = run_scenario(load_scenario(name, fmu_dir, overrides={f"{plant.name}.Y_0": y0}))
            moved = np.zeros(scenario.n_steps + 1, dtype=bool)
            for col in ("plant.Y_mv", "plant.Z_mv"):
                moved |= np.abs(other.data[col] - ours.data[col]) >= REPRODUCIBLE
            cache[name] = int(np.argmax(moved)) if moved.any() else scenario.n_steps + 1
        return cache[name]

    return get


#: (host, scenario) pairs of the closed loop from the SSP export: fig2-quasi sets the Enumeration
#: discretization = 1 (not its default), which Ecos and libcosim cannot apply (see the test below)
SSP_RUNS = [("libcosim", "fig2-mean"), ("ecos", "fig2-mean"),
            ("omsimulator", "fig2-mean"), ("omsimulator", "fig2-quasi"), ("omsimulator", "fig2-pid")]


def _assert_equal_to_master(theirs: Any, scenario: Scenario, ours: RunResult, label: str, k0: int) -> None:
    """``Y_mv`` and ``Z_mv`` equal to 1e-9 m at samples ``0 .. k0 - 1`` (see
    :data:`ROUNDING_PERTURBATION`), which must be at least 60 % of the run."""
    np.testing.assert_array_equal(theirs["time"], ours.data["time"])
    assert k0 >= 0.6 * (scenario.n_steps + 1), f"{label}: our master reproducible only to sample {k0}"
    for col in ("plant.Y_mv", "plant.Z_mv"):
        assert theirs[col].shape == ours.data[col].shape == (scenario.n_steps + 1,)
        np.testing.assert_allclose(theirs[col][:k0], ours.data[col][:k0], rtol=0, atol=1e-9,
                                   err_msg=f"{label} {col} (samples 0..{k0 - 1})")
    assert np.ptp(ours.data["plant.Y_mv"][:k0]) > 5e-5   # the shaft moved: not two resting shafts


@pytest.mark.parametrize(("host", "name"), SSP_RUNS)
def test_closed_loop_from_the_ssp_export_equals_our_master(master_runs: Any, reproducible_samples: Any,
                                                           fmu_dir: Path, tmp_path: Path, host: str,
                                                           name: str) -> None:
    """The scenario exported as SSP and run by libcosim (``CosimExecution.from_ssp_file``), Ecos
    (``EcosSimulation(ssp_path=...)``, with the export's one named parameter set) or OMSimulator
    (``importFile`` of the archive as exported, then ``doStep`` to the stop time), in a process
    of its own: ``Y_mv`` and ``Z_mv`` equal our master's to 1e-9 m at every sample where our
    master is reproducible at rounding level (all of fig2-mean and fig2-quasi, the first 0.07 s
    of fig2-pid; see :data:`ROUNDING_PERTURBATION`), and the process exits with status 0."""
    if host == "omsimulator":
        oms = omsimulator_home()
    else:
        pytest.importorskip("libcosimpy" if host == "libcosim" else "ecospy", reason="in the test extra")
    scenario, ours = master_runs(name)
    out = tmp_path / f"{host}.npz"
    env = {**STRIPPED, "HOME": str(tmp_path)}
    if host == "omsimulator":
        env["OMSIMULATOR_HOME"] = str(oms)
    done = subprocess.run([sys.executable, str(HOSTS_SCRIPT), "ssp", host, scenario.name, str(fmu_dir), str(out)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=TIMEOUT, check=False)
    assert out.is_file(), f"{host} did not run the SSP export: exit status {done.returncode}: ...{done.stderr[-2000:]}"
    theirs = np.load(out)
    _assert_equal_to_master(theirs, scenario, ours, f"{host} {name}", reproducible_samples(name))
    if "reported_time" in theirs:             # OMSimulator accumulates t += h: close, not equal
        np.testing.assert_allclose(theirs["reported_time"], ours.data["time"], rtol=1e-9, atol=1e-15)
    assert done.returncode == 0, f"{host} ran the loop, but exited with status {done.returncode}: {done.stderr[-2000:]}"


@pytest.mark.parametrize(("host", "product"), [("ecos", "Ecos 0.7.2"), ("libcosim", "libcosim 0.11.2")])
def test_ecos_and_libcosim_refuse_a_non_default_enumeration(fmu_dir: Path, tmp_path: Path, host: str,
                                                            product: str) -> None:
    """``fig2-quasi`` sets ``discretization = 1``, an Enumeration; Ecos 0.7.2 and libcosim 0.11.2
    (libcosimpy 0.0.6) ignore FMI 2.0 Enumeration variables (they would run mean-value, 39.6 um
    off; libcosim logs "Enumeration variable type not supported" and "No such variable:
    controller:discretization"), so our runners refuse the scenario with one line instead of
    returning another scenario's result."""
    pytest.importorskip("ecospy" if host == "ecos" else "libcosimpy", reason="in the test extra")
    out = tmp_path / f"{host}.npz"
    done = subprocess.run([sys.executable, str(HOSTS_SCRIPT), "ssp", host, "fig2-quasi", str(fmu_dir), str(out)],
                          capture_output=True, text=True, env={**STRIPPED, "HOME": str(tmp_path)}, cwd=tmp_path,
                          timeout=TIMEOUT, check=False)
    assert done.returncode == 1 and not out.exists(), done.stderr[-2000:]
    error = [ln for ln in done.stderr.splitlines() if ln.startswith("ERROR:")]
    assert len(error) == 1 and "controller.discretization = 1 (quasi_continuous)" in error[0], done.stderr[-2000:]
    assert f"{product} ignores" in error[0], error[0]


@pytest.mark.parametrize("name", ["fig2-mean", "fig2-quasi", "fig2-pid"])
def test_omsimulator_command_line_runs_the_ssp_export(master_runs: Any, reproducible_samples: Any,
                                                      tmp_path: Path, name: str) -> None:
    """``OMSimulator --stopTime=0.1 fig2_x.ssp`` (the archive as exported, the portable build of
    the FMUs, ``env -i PATH=/usr/bin:/bin``, no options but the stop time and the result file):
    the step comes from the archive's ``oms:FixedStepMaster``, the run ends at the stop time,
    exit status 0, no algebraic loop reported, ``Y_mv`` and ``Z_mv`` equal our master's to
    1e-9 m at every row of the result file where our master is reproducible (see
    :data:`ROUNDING_PERTURBATION`).  The stop time must be given: for an ``.ssp`` file
    OMSimulator 3.0.0's command line sets the model's start and stop time from its own options,
    whose defaults (0 s, 1 s) replace the archive's ``ssd:DefaultExperiment``
    (``oms_RunFile`` in ``src/OMSimulatorLib/OMSimulator.cpp``); its Python API keeps the
    archive's 0.1 s."""
    from orchestrator.fmu_build.build import build_fmus
    from orchestrator.ssp import export_ssp

    omsimulator_home()
    scenario, ours = master_runs(name)
    folder = tmp_path / "fmu"
    build_fmus(folder, [inst.fmu.stem for inst in scenario.instances], portable=True)
    ssp = export_ssp(load_scenario(name, folder), tmp_path / f"{name}.ssp", notes=False)
    done, result = _omsimulator_cli(ssp, tmp_path, f"--stopTime={scenario.final_time!r}")
    text = done.stdout + done.stderr
    assert done.returncode == 0 and result.is_file(), f"exit status {done.returncode}: ...{text[-2000:]}"
    assert "algebraic loop" not in text.lower(), text[-2000:]
    cols = _csv_columns(result)
    t = cols["time"]
    k = np.rint(t / scenario.step_size).astype(int)
    assert np.allclose(t, k * scenario.step_size, rtol=1e-9, atol=1e-12)
    assert k[0] == 0 and k.max() == scenario.n_steps and set(k) == set(range(scenario.n_steps + 1)), \
        f"the result file's time runs from {t[0]!r} to {t.max()!r} s, not every step of the scenario's"
    k0 = reproducible_samples(name)
    assert k0 >= 0.6 * (scenario.n_steps + 1)
    rows = k < k0
    for col in ("plant.Y_mv", "plant.Z_mv"):
        column = next(c for c in cols if c.endswith(f".{col}"))
        np.testing.assert_allclose(cols[column][rows], ours.data[col][k[rows]], rtol=0, atol=1e-9,
                                   err_msg=f"{name} {col} (samples 0..{k0 - 1})")
