"""Conformance suite (issue 14): every FMU through every FMI host that installs from PyPI or
Debian in CI's time, and the closed loop ``fig2-mean`` from our SSP export in libcosim and Ecos.

Hosts, each run in a subprocess of its own (its exit status is checked):

* ``fmpy``: FMPy's ``FMU2Slave`` (FMI 2.0 calls one by one);
* ``fmuloader``: ``fmuloader.fmi2.Fmi2Slave``;
* ``libcosim``: DNV's libcosim through ``libcosimpy`` (a local slave in a fixed-step execution);
* ``ecos``, ``ecos-proxy``: Ecos through ``ecospy``, the FMU in-process and out of process
  behind Ecos's ``proxyfmu`` server (a C++ program: a C host);
* ``c-host``: ``tests/c_host/fmu_host.c``, a C host without any FMI library;
* ``ecos-cli``: Ecos's command line ``ecos simulate`` (C++), from the ecospy wheel.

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
PYTHON_HOSTS = ("fmpy", "fmuloader", "libcosim", "ecos", "ecos-proxy")
#: Hosts that load the FMU into a process without a Python of its own: they get the portable build.
C_HOSTS = ("c-host", "ecos-proxy", "ecos-cli")
#: Hosts whose API reads outputs between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
READS_IN_INIT = ("fmpy", "fmuloader", "c-host")
STRIPPED = {"PATH": "/usr/bin:/bin"}
TIMEOUT = 600


@dataclass
class HostRun:
    """One host process: its exit status, stderr and what it reported."""

    returncode: int
    stderr: str
    result: dict[str, Any] | None   # {"init", "after_init", "final", "time", "freed", ...}

    def why(self) -> str:
        return f"exit status {self.returncode}; stderr: ...{self.stderr[-1500:]}"


def _env(home: Path) -> dict[str, str]:
    return {**STRIPPED, "HOME": str(home)}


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


def _run_python_host(host: str, fmu: Path, model: str, home: Path) -> HostRun:
    if host == "fmuloader":
        pytest.importorskip("fmuloader", reason="fmuloader is in the test extra")
        # fmuloader 0.1.2rc0 binds every FMI 2.0 Model Exchange function at load; FMI 2.0
        # (section 2.3) asks them only of Model Exchange FMUs, our loader exports stubs
        assert _exports_model_exchange(fmu, model), "the binary lacks the Model Exchange stubs"
    if host == "libcosim":
        pytest.importorskip("libcosimpy", reason="libcosimpy is in the test extra")
    if host.startswith("ecos"):
        _ecospy_binaries()
    done = subprocess.run([sys.executable, str(HOSTS_SCRIPT), "fmu", host, str(fmu), repr(STEP), str(N_STEPS),
                           json.dumps(START[model])], capture_output=True, text=True, env=_env(home),
                          cwd=home, timeout=TIMEOUT, check=False)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
    result = json.loads(lines[-1][len("RESULT "):]) if lines else None
    return HostRun(done.returncode, done.stderr, result)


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
            from orchestrator.build import build_fmus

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
                                  else _run_python_host(host, fmu, model, home))
        return cache[host, model]

    return run


ALL_HOSTS = (*PYTHON_HOSTS, "c-host")


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("host", ALL_HOSTS)
def test_host_runs_the_fmu_and_exits_cleanly(host_runs: Any, host: str, model: str) -> None:
    """Instantiate, start values, initialize, 0.05 s of steps, terminate, free: every call
    succeeds (a host raises or stops at the first failing status) and the process exits with
    status 0, which rules out aborts at exit (issue 14 item 4) and, for the C hosts, an embedded
    runtime that cannot start under a stripped ``PATH`` (item 3)."""
    run = host_runs(host, model)
    assert run.result is not None, f"{host} did not complete the FMU's life cycle: {run.why()}"
    assert run.result["freed"] and run.result["time"] == pytest.approx(N_STEPS * STEP, rel=1e-12)
    assert run.returncode == 0, f"{host} completed the life cycle, but {run.why()}"


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("host", READS_IN_INIT)
def test_outputs_are_computed_in_initialization_mode(host_runs: Any, host: str, model: str) -> None:
    """Every Real output read between ``fmi2EnterInitializationMode`` and
    ``fmi2ExitInitializationMode`` equals the value read right after (issue 14 item 1), and the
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


# ----------------------------------------------------------------------------- SSP: closed loop
@pytest.fixture(scope="module")
def fig2(fmu_dir: Path) -> tuple[Scenario, RunResult]:
    scenario = load_scenario("fig2-mean", fmu_dir)
    return scenario, run_scenario(scenario)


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
    assert set(sets[scenario.name]) == expected and len(expected) > 2
    assert root.find("ssd:System/ssd:ParameterBindings", ns) is None  # no second, overriding copy


@pytest.mark.parametrize("host", ["libcosim", "ecos"])
def test_closed_loop_from_the_ssp_export_equals_our_master(fig2: tuple[Scenario, RunResult], fmu_dir: Path,
                                                           tmp_path: Path, host: str) -> None:
    """``fig2-mean`` exported as SSP and run by libcosim (``CosimExecution.from_ssp_file``) or
    Ecos (``EcosSimulation(ssp_path=...)``, with the export's one named parameter set), in a
    process of its own: ``Y_mv`` and ``Z_mv`` equal our master's to 1e-9 m at every sample, and
    the process exits with status 0."""
    pytest.importorskip("libcosimpy" if host == "libcosim" else "ecospy", reason="in the test extra")
    scenario, ours = fig2
    out = tmp_path / f"{host}.npz"
    done = subprocess.run([sys.executable, str(HOSTS_SCRIPT), "ssp", host, scenario.name, str(fmu_dir), str(out)],
                          capture_output=True, text=True, env={**STRIPPED, "HOME": str(tmp_path)}, cwd=tmp_path,
                          timeout=TIMEOUT, check=False)
    assert out.is_file(), f"{host} did not run the SSP export: exit status {done.returncode}: ...{done.stderr[-2000:]}"
    theirs = np.load(out)
    np.testing.assert_array_equal(theirs["time"], ours.data["time"])
    for col in ("plant.Y_mv", "plant.Z_mv"):
        assert theirs[col].shape == ours.data[col].shape == (scenario.n_steps + 1,)
        np.testing.assert_allclose(theirs[col], ours.data[col], rtol=0, atol=1e-9, err_msg=f"{host} {col}")
    assert np.ptp(ours.data["plant.Y_mv"]) > 5e-5   # the shaft moved: not two resting shafts
    assert done.returncode == 0, f"{host} ran the loop, but exited with status {done.returncode}: {done.stderr[-2000:]}"
