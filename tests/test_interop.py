"""Our FMUs in other FMI tools (issue 6): a C host, Debian's system Python, libcosim, SSP,
a vendor plant behind a declared variable mapping, and FMI compliance checkers."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.embedding import HostSupport, boot_module_name, detect_host_support, prepare_for_hosts
from orchestrator.master import RunResult, run_scenario
from orchestrator.scenario import Scenario, load_scenario, read_interface

C_HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmu_host.c"

#: Shortened runs (communication step 0.1 ms): enough for transients of Figs. 2 and 3.
SHORT = {"scenario.stop_time": 0.03}


def _clean_env() -> dict[str, str]:
    """The environment of a host that knows nothing of Python."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != bindir)
    return env


@pytest.fixture(scope="module")
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``tests/c_host/fmu_host.c`` compiled with the system C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) on this machine: the C host test needs one")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Werror", "-o", str(exe), str(C_HOST_SOURCE), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def _write_plan(scenario: Scenario, folder: Path) -> tuple[Path, list[str]]:
    """A plan for ``fmu_host`` equivalent to ``scenario``; returns it and the recorded columns."""
    lines: list[str] = []
    ifaces = {}
    for inst in scenario.instances:
        iface = ifaces[inst.name] = read_interface(inst.fmu)
        unzip = folder / inst.name
        with zipfile.ZipFile(inst.fmu) as z:
            z.extractall(unzip)
        lines.append(f"fmu {inst.name} {unzip} {iface.model_identifier} {iface.guid}")
        for name, value in inst.parameters.items():
            var = iface.variables[name]
            if var.kind == "float":
                lines.append(f"real {inst.name} {var.value_reference} {float(value)!r}")
            elif var.kind == "int":
                lines.append(f"integer {inst.name} {var.value_reference} {int(value)}")
            else:
                assert var.kind == "string", name
                text = json.dumps(json.loads(str(value)), separators=(",", ":"))  # one line
                lines.append(f"string {inst.name} {var.value_reference} {text}")
    for c in scenario.connections:
        src = ifaces[c.source.instance].variables[c.source.name]
        dst = ifaces[c.target.instance].variables[c.target.name]
        assert src.kind == dst.kind == "float", str(c)
        lines.append(f"connect {c.source.instance} {src.value_reference} "
                     f"{c.target.instance} {dst.value_reference}")
    columns = []
    for ref in scenario.record:
        var = ifaces[ref.instance].variables[ref.name]
        if var.kind == "float":
            lines.append(f"record {ref.instance} {var.value_reference}")
            columns.append(str(ref))
    lines.append(f"run {scenario.n_steps} {scenario.step_size!r}")
    plan = folder / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan, columns


def _run_c_host(exe: Path, plan: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env=_clean_env(),
                          timeout=600, check=False)


@pytest.fixture(scope="module")
def fig2_short(fmu_dir: Path) -> tuple[Scenario, RunResult]:
    scenario = load_scenario("fig2-mean", fmu_dir, SHORT)
    return scenario, run_scenario(scenario)


# ----------------------------------------------------------------------------- item 1: C host
def test_built_binary_names_libpython(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    support = detect_host_support()
    assert support.patches_binaries, f"this machine should support C hosts: {support}"
    for model, fmu in fmu_paths.items():
        with zipfile.ZipFile(fmu) as z:
            binary = tmp_path / f"{model}.so"
            binary.write_bytes(z.read(f"binaries/linux64/{model}.so"))
            slave = z.read("resources/slavemodule.txt").decode().strip()
            assert slave.startswith("fmuboot_") and f"resources/{slave}.py" in z.namelist()
        needed = subprocess.run([str(support.patchelf), "--print-needed", str(binary)],
                                capture_output=True, text=True, check=True).stdout.split()
        assert support.libpython is not None and support.libpython.name in needed, model
        rpath = subprocess.run([str(support.patchelf), "--print-rpath", str(binary)],
                               capture_output=True, text=True, check=True).stdout.strip()
        assert rpath == str(support.libpython.parent)


def test_without_patchelf_the_binary_is_left_alone() -> None:
    entries = {"binaries/linux64/M.so": b"\x7fELF original", "resources/slavemodule.txt": b"m",
               "resources/m.py": b"class M: pass\n"}
    support = HostSupport(libpython=Path("/nonexistent/libpython3.11.so.1.0"), patchelf=None,
                          site_dirs=("/somewhere/site-packages",), python_version=(3, 11))
    assert not support.patches_binaries
    out = prepare_for_hosts(entries, "M", "m", "M", support)
    assert out["binaries/linux64/M.so"] == b"\x7fELF original"
    assert out["resources/slavemodule.txt"] == boot_module_name("m").encode()
    boot = out[f"resources/{boot_module_name('m')}.py"].decode()
    assert "from m import M" in boot and "'/somewhere/site-packages'" in boot
    compile(boot, "boot", "exec")  # valid Python
    assert entries["resources/slavemodule.txt"] == b"m"  # input not modified


def test_c_host_closed_loop_equals_the_fmpy_master(c_host: Path, fig2_short: tuple[Scenario, RunResult],
                                                   tmp_path: Path) -> None:
    """Plant and controller dlopen'ed by a C program without LD_PRELOAD or PYTHONPATH."""
    scenario, ours = fig2_short
    plan, columns = _write_plan(scenario, tmp_path)
    done = _run_c_host(c_host, plan)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = np.loadtxt(done.stdout.splitlines(), delimiter=",", ndmin=2)
    assert rows.shape == (scenario.n_steps + 1, len(columns) + 1)
    np.testing.assert_array_equal(rows[:, 0], ours.data["time"])
    for j, col in enumerate(columns, start=1):
        np.testing.assert_allclose(rows[:, j], ours.data[col], rtol=0, atol=1e-12, err_msg=col)
    # the run did something: the shaft moved and the controller drove the coils
    assert np.ptp(ours.data["plant.Y_mv"]) > 1e-5
    assert np.max(ours.data["controller.i_vy_p"]) > 1.0


def test_c_host_exits_cleanly_every_time(c_host: Path, fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """PythonFMU finalizes Python at process exit; without the exit guard of the entry module
    that crashed about every second run of a C host (scipy's uarray objects)."""
    fmu = fmu_paths["ShaftPlantCurrent"]
    iface = read_interface(fmu)
    unzip = tmp_path / "plant"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    vr = {name: v.value_reference for name, v in iface.variables.items()}
    plan = tmp_path / "drop.txt"
    plan.write_text(f"fmu plant {unzip} {iface.model_identifier} {iface.guid}\n"
                    f"real plant {vr['Y_0']} -1e-4\nrecord plant {vr['Y']}\nrun 4 0.001\n")
    g = 9.81
    for _ in range(6):
        done = _run_c_host(c_host, plan)
        assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
        rows = np.loadtxt(done.stdout.splitlines(), delimiter=",", ndmin=2)
        np.testing.assert_allclose(rows[:, 1], -1e-4 - 0.5 * g * rows[:, 0] ** 2, rtol=0, atol=1e-12)


def _system_python() -> Path:
    """Debian's ``/usr/bin/python3`` (statically linked, no numpy) if it is a Python 3.11."""
    exe = Path("/usr/bin/python3")
    if not exe.is_file():
        pytest.skip("no /usr/bin/python3 on this machine")
    version = subprocess.run([str(exe), "-c", "import sys; print(sys.version_info[:2])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    if version != str(tuple(sys.version_info[:2])):
        pytest.skip(f"/usr/bin/python3 is Python {version}, the FMUs were built with {sys.version_info[:2]}")
    return exe


def test_other_python_host_finds_the_build_environment(fig2_short: tuple[Scenario, RunResult],
                                                       tmp_path: Path) -> None:
    """A second interpreter (Debian's static python3, no numpy of its own) loads the FMUs with
    ctypes; numpy and scipy come from the environment that built them."""
    exe = _system_python()
    scenario, ours = fig2_short
    plan, columns = _write_plan(scenario, tmp_path)
    done = subprocess.run([str(exe), str(C_HOST_SOURCE.parent / "ctypes_host.py"), str(plan)],
                          capture_output=True, text=True, env=_clean_env(), timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = np.loadtxt(done.stdout.splitlines(), delimiter=",", ndmin=2)
    assert rows.shape == (scenario.n_steps + 1, len(columns) + 1)
    for j, col in enumerate(columns, start=1):
        np.testing.assert_allclose(rows[:, j], ours.data[col], rtol=0, atol=1e-12, err_msg=col)
