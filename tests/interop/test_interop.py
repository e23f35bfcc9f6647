"""Our FMUs in other FMI tools: a C host, Debian's system Python, libcosim, SSP,
a vendor plant behind a declared variable mapping, and FMI compliance checkers."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from orchestrator.fmu_build.embedding import (
    BOOT_MODULE,
    HostSupport,
    boot_module_name,
    detect_host_support,
    prepare_for_hosts,
)
from orchestrator.master import RunResult, run_scenario
from orchestrator.scenario import Scenario, load_scenario, read_interface

C_HOST_SOURCE = Path(__file__).resolve().parents[1] / "c_host" / "fmu_host.c"
STDLIB_HOST = Path(__file__).resolve().parents[2] / "orchestrator" / "stdlib_host.py"

#: Shortened runs (communication step 0.1 ms): enough for transients of Figs. 2 and 3.
SHORT = {"scenario.stop_time": 0.03}


def _attr(root: ET.Element, path: str, name: str) -> str:
    """Attribute ``name`` of the SSD element at ``path`` below ``root`` (both must exist)."""
    from orchestrator.ssp import SSD_NAMESPACES

    el = root.find(path, SSD_NAMESPACES)
    assert el is not None, path
    value = el.get(name)
    assert value is not None, (path, name)
    return value


def _clean_env() -> dict[str, str]:
    """The environment of a host that knows nothing of Python."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != bindir)
    return env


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
    env = _clean_env()
    # Our native wrapper loads libpython by its soname before the build's recorded path, which
    # here finds Debian's libpython3.11 (no numpy): choose the building runtime explicitly.
    support = detect_host_support()
    if support.libpython is not None:
        env["MAGLEV_LIBPYTHON"] = str(support.libpython)
    return subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env=env,
                          timeout=600, check=False)


@pytest.fixture(scope="module")
def fig2_short(fmu_dir: Path) -> tuple[Scenario, RunResult]:
    scenario = load_scenario("fig2-mean", fmu_dir, SHORT)
    return scenario, run_scenario(scenario)


# ----------------------------------------------------------------------------- item 1: C host
def test_built_binary_names_libpython(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """Our native wrapper (a C compiler exists) needs neither a libpython entry nor a RUNPATH
    (it finds the runtime itself: tests/fmu/test_native_wrapper.py); PythonFMU's binary, the
    fallback, gets both from patchelf."""
    from orchestrator.fmu_build.native_build import bridge_file_name, find_compiler

    support = detect_host_support()
    assert support.patches_binaries, f"this machine should support C hosts: {support}"
    for model, fmu in fmu_paths.items():
        with zipfile.ZipFile(fmu) as z:
            binary = tmp_path / f"{model}.so"
            binary.write_bytes(z.read(f"binaries/linux64/{model}.so"))
            slave = z.read("resources/slavemodule.txt").decode().strip()
            assert slave.startswith("fmuboot_") and f"resources/{slave}.py" in z.namelist()
            native = f"binaries/linux64/{bridge_file_name(model)}" in z.namelist()
        assert native == (find_compiler() is not None), model
        needed = subprocess.run([str(support.patchelf), "--print-needed", str(binary)],
                                capture_output=True, text=True, check=True).stdout.split()
        rpath = subprocess.run([str(support.patchelf), "--print-rpath", str(binary)],
                               capture_output=True, text=True, check=True).stdout.strip()
        if native:
            assert not any(n.startswith("libpython") for n in needed) and rpath == "", model
            continue
        assert support.libpython is not None and support.libpython.name in needed, model
        assert rpath == str(support.libpython.parent)


def test_without_patchelf_the_binary_is_left_alone() -> None:
    entries = {"binaries/linux64/M.so": b"\x7fELF original", "resources/slavemodule.txt": b"m",
               "resources/m.py": b"class M: pass\n"}
    support = HostSupport(libpython=Path("/nonexistent/libpython3.11.so.1.0"), patchelf=None,
                          site_dirs=("/somewhere/site-packages",), python_version=(3, 11))
    assert not support.patches_binaries
    out = prepare_for_hosts(entries, "M", "m", "M", support, native_wrapper=False)
    assert out["binaries/linux64/M.so"] == b"\x7fELF original"
    assert out["resources/slavemodule.txt"] == boot_module_name("m").encode()
    assert out[f"resources/{boot_module_name('m')}.py"] == BOOT_MODULE.read_bytes()   # copied unchanged
    data = json.loads(out["resources/fmuboot.json"])
    assert (data["slave_module"], data["slave_class"], data["model"]) == ("m", "M", "M")
    assert data["site_dirs"] == [] and data["build_python"] == [3, 11]   # not recorded
    asked = prepare_for_hosts(entries, "M", "m", "M", support, build_site_packages=True)
    assert json.loads(asked["resources/fmuboot.json"])["site_dirs"] == ["/somewhere/site-packages"]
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


def test_other_python_host_runs_the_portable_fmus(portable_fmu_dir: Path, fig2_short: tuple[Scenario, RunResult],
                                                 tmp_path: Path) -> None:
    """A second interpreter (Debian's static python3, no numpy of its own) loads the portable
    FMUs with ctypes: numpy, numba and llvmlite come from the FMUs themselves."""
    exe = _system_python()
    _, ours = fig2_short
    scenario = load_scenario("fig2-mean", portable_fmu_dir, SHORT)
    plan, columns = _write_plan(scenario, tmp_path)
    done = subprocess.run([str(exe), str(STDLIB_HOST), str(plan)],
                          capture_output=True, text=True, env=_clean_env(), timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = np.loadtxt(done.stdout.splitlines(), delimiter=",", ndmin=2)
    assert rows.shape == (scenario.n_steps + 1, len(columns) + 1)
    for j, col in enumerate(columns, start=1):
        np.testing.assert_allclose(rows[:, j], ours.data[col], rtol=0, atol=1e-12, err_msg=col)


def test_other_python_host_is_told_what_the_default_build_needs(fig2_short: tuple[Scenario, RunResult],
                                                                 tmp_path: Path) -> None:
    """The default build in an interpreter without numpy: the log names numpy and the remedy."""
    exe = _system_python()
    done = subprocess.run([str(exe), "-c", "import numpy"], capture_output=True, text=True, check=False)
    if done.returncode == 0:
        pytest.skip("/usr/bin/python3 has numpy here: nothing is missing")
    scenario, _ = fig2_short
    plan, _ = _write_plan(scenario, tmp_path)
    done = subprocess.run([str(exe), str(STDLIB_HOST), str(plan)],
                          capture_output=True, text=True, env=_clean_env(), timeout=600, check=False)
    assert done.returncode != 0
    assert "No module named 'numpy'" in done.stderr and "--portable" in done.stderr, done.stderr[-2000:]


# ----------------------------------------------------------------------------- item 2: libcosim
@pytest.mark.parametrize("name", ["fig2-mean", "fig3-mean"])
def test_libcosim_agrees_with_the_fmpy_master(fmu_dir: Path, tmp_path: Path, name: str) -> None:
    """A second, independent master (DNV's libcosim) runs our SSP export of the scenario."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is in the test extra")
    from orchestrator.libcosim_runner import run_libcosim

    scenario = load_scenario(name, fmu_dir)
    theirs = run_libcosim(scenario, tmp_path)
    ours = run_scenario(scenario)
    assert (tmp_path / f"{name}.ssp").is_file()
    np.testing.assert_array_equal(theirs.data["time"], ours.data["time"])
    for col in ("plant.Y_mv", "plant.Z_mv"):
        assert theirs.data[col].shape == ours.data[col].shape == (scenario.n_steps + 1,)
        np.testing.assert_allclose(theirs.data[col], ours.data[col], rtol=0, atol=1e-9, err_msg=col)
    moving = "plant.Z_mv" if name.startswith("fig3") else "plant.Y_mv"
    assert np.ptp(ours.data[moving]) > 5e-5  # the comparison is not between two resting shafts


def test_libcosim_step_must_be_whole_nanoseconds() -> None:
    from orchestrator.errors import ScenarioError
    from orchestrator.libcosim_runner import step_size_ns

    assert step_size_ns(1e-4) == 100_000
    assert step_size_ns(2.5e-5) == 25_000
    for bad in (0.5e-3 / 3, 1.5e-10):  # Ta/3 at Ta = 0.5 ms is 166666.67 ns
        with pytest.raises(ScenarioError, match="nanoseconds"):
            step_size_ns(bad)


# ----------------------------------------------------------------------------- item 3: SSP export
def test_export_ssp_cli_writes_a_valid_archive(fmu_dir: Path, tmp_path: Path) -> None:
    from fmpy.ssp.ssd import read_ssd

    from orchestrator.cli import main
    from orchestrator.ssp import SSD_NAMESPACES

    out = tmp_path / "fig2.ssp"
    assert main(["export-ssp", "fig2-mean", "-o", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    ssd = read_ssd(str(out))  # validates against the SSP 1.0 schema
    scenario = load_scenario("fig2-mean", fmu_dir)
    system = ssd.system
    assert system is not None
    assert [e.name for e in system.elements] == ["plant", "controller"]
    assert len(system.connections) == len(scenario.connections) > 10
    pairs = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections}
    assert ("plant", "Y_mv", "controller", "Y_mv") in pairs and ("controller", "i_vy_p", "plant", "i_vy_p") in pairs
    with zipfile.ZipFile(out) as z:
        for inst in scenario.instances:
            assert z.read(f"resources/{inst.fmu.name}") == inst.fmu.read_bytes()
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = SSD_NAMESPACES
    plant = root.find("ssd:System/ssd:Elements/ssd:Component[@name='plant']", ns)
    assert plant is not None and plant.get("source") == "resources/ShaftPlantCurrent.fmu"
    y_mv = plant.find("ssd:Connectors/ssd:Connector[@name='Y_mv']", ns)
    assert y_mv is not None and y_mv.get("kind") == "output"
    assert _attr(y_mv, "ssc:Real", "unit") == "m"
    y0 = ".//ssv:Parameter[@name='Y_0']/ssv:Real"
    assert float(_attr(plant, y0, "value")) == -1e-4 and _attr(plant, y0, "unit") == "m"
    traj = _attr(root, ".//ssd:Component[@name='controller']//ssv:Parameter[@name='trajectory']/ssv:String", "value")
    assert json.loads(traj) == json.loads(str(scenario.instance("controller").parameters["trajectory"]))
    newton = {u.name: u for u in ssd.units}["N.m"]
    assert (newton.kg, newton.m, newton.s) == (1, 2, -2)
    assert float(_attr(root, "ssd:DefaultExperiment//osp:FixedStepAlgorithm", "baseStepSize")) == scenario.step_size
    assert float(_attr(root, "ssd:DefaultExperiment", "stopTime")) == pytest.approx(0.1)


# ----------------------------------------------------------------------------- item 4: vendor plant
VENDOR_SCRIPT = Path(__file__).resolve().parents[1] / "vendor_plant" / "acme_shaft_plant.py"
_VENDOR_COILS = {"x_p": "coil_axial_front_mA", "x_n": "coil_axial_rear_mA",
                 "vy_p": "coil_A_upper_mA", "vy_n": "coil_A_lower_mA",
                 "hy_p": "coil_B_upper_mA", "hy_n": "coil_B_lower_mA",
                 "vz_p": "coil_A_left_mA", "vz_n": "coil_A_right_mA",
                 "hz_p": "coil_B_left_mA", "hz_n": "coil_B_right_mA"}
#: our plant's interface onto the vendor's variables (the [fmus.plant.map] table)
VENDOR_MAP: dict[str, Any] = {
    "X": {"variable": "axial_um", "unit": "m"},
    "Y_mv": {"variable": "gap_A_vert_um", "unit": "m", "sign": -1, "offset": 250.0},
    "Y_mh": {"variable": "gap_B_vert_um", "unit": "m", "sign": -1, "offset": 250.0},
    "Z_mv": {"variable": "gap_A_horiz_um", "unit": "m", "offset": 100.0},
    "Z_mh": {"variable": "gap_B_horiz_um", "unit": "m", "offset": 100.0},
    "omega": {"variable": "speed_rpm", "unit": "rad/s"},
    "phi": {"variable": "angle_deg", "unit": "rad"},
    "Y": {"variable": "centre_vert_um", "unit": "m", "sign": -1},
    "Z": {"variable": "centre_horiz_um", "unit": "m"},
    "D_phi": {"variable": "torque_mNm", "unit": "N.m"},
    "Y_0": {"variable": "init_centre_vert_um", "unit": "m", "sign": -1},
    "omega_0": {"variable": "init_speed_rpm", "unit": "rad/s"},
    **{f"i_{c}": {"variable": v, "unit": "A"} for c, v in _VENDOR_COILS.items()},
}


@pytest.fixture(scope="module")
def vendor_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The stand-in vendor plant (FMI 3.0, pythonfmu3), bundling the project's shaft model."""
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 is in the test extra")
    from pythonfmu3 import FmuBuilder

    import maglev_plant
    import maglev_shaft

    saved = list(sys.path)
    try:
        fmu = FmuBuilder.build_FMU(VENDOR_SCRIPT, dest=tmp_path_factory.mktemp("vendor"),
                                   project_files=[Path(maglev_shaft.__file__).parent,
                                                  Path(maglev_plant.__file__).parent])
    finally:
        sys.path[:] = saved
        sys.modules.pop(VENDOR_SCRIPT.stem, None)
    return Path(fmu)


def _vendor_raw(vendor_fmu: Path, base: str = "fig2-mean", **plant: Any) -> dict[str, Any]:
    import tomllib

    from orchestrator.scenario import BUILTIN_DIR

    raw = tomllib.loads((BUILTIN_DIR / f"{base}.toml").read_text())
    raw["scenario"]["name"] = f"{base}-vendor"
    params = {"Y_0": -1e-4} if base.startswith("fig2") else {"omega_0": 500.0}
    raw["fmus"]["plant"] = {"fmu": str(vendor_fmu), "parameters": params, "map": dict(VENDOR_MAP), **plant}
    raw["record"]["variables"] = [v for v in raw["record"]["variables"]
                                  if not v.startswith("plant.") or v.split(".", 1)[1] in VENDOR_MAP]
    # the vendor plant has no P_loss: metrics that use unrecorded columns are refused at load
    coils = raw.get("metrics", {}).get("coils", {})
    if coils.get("power", "").split(".", 1)[-1] not in VENDOR_MAP:
        coils.pop("power", None)
    return raw


def test_vendor_plant_shares_none_of_our_names(vendor_fmu: Path, fmu_paths: dict[str, Path]) -> None:
    theirs = read_interface(vendor_fmu)
    ours = read_interface(fmu_paths["ShaftPlantCurrent"])
    assert theirs.fmi_version == "3.0"
    shared = {n for n, v in theirs.variables.items() if v.causality in ("input", "output")} & set(ours.variables)
    assert not shared
    assert {v.unit for v in theirs.inputs} == {"mA", "mN.m"}
    assert {"um", "rpm", "deg"} <= {v.unit for v in theirs.outputs}


def test_vendor_plant_closes_the_loop_like_ours(vendor_fmu: Path, fmu_dir: Path) -> None:
    from orchestrator.scenario import scenario_from_dict

    scenario = scenario_from_dict(_vendor_raw(vendor_fmu), fmu_dir=fmu_dir)
    plant = scenario.instance("plant")
    assert plant.mapping["Y_mv"].scale == -1e6 and plant.mapping["i_vy_p"].scale == pytest.approx(1e3)
    vendor = run_scenario(scenario)
    ours = run_scenario(load_scenario("fig2-mean", fmu_dir))
    for col in ("plant.Y", "plant.Z", "plant.X", "plant.Y_mv", "plant.Y_mh", "plant.Z_mv", "plant.Z_mh"):
        assert np.max(np.abs(vendor.data[col] - ours.data[col])) < 5e-9, col
    np.testing.assert_allclose(vendor.data["controller.i_vy_p"], ours.data["controller.i_vy_p"], atol=1e-9)
    assert np.ptp(ours.data["plant.Y"]) > 1.5e-4  # the transitions of Fig. 2 happened
    # the recorded plant values are in our units although the vendor's are um, mA and rpm
    assert vendor.data["plant.Y"][0] == pytest.approx(-1e-4, abs=1e-15)


def test_vendor_mapping_with_spin_and_libcosim_ssp(vendor_fmu: Path, fmu_dir: Path, tmp_path: Path) -> None:
    """Mapped parameters (rpm) and the SSP export of a mapping (ssc:LinearTransformation)."""
    from fmpy.ssp.ssd import read_ssd

    from orchestrator.scenario import scenario_from_dict
    from orchestrator.ssp import SSD_NAMESPACES, export_ssp

    raw = _vendor_raw(vendor_fmu, "fig3-mean")
    raw["scenario"]["stop_time"] = 0.01
    scenario = scenario_from_dict(raw, fmu_dir=fmu_dir)
    run = run_scenario(scenario)
    np.testing.assert_allclose(run.data["plant.omega"], 500.0, rtol=1e-12)
    ssp = export_ssp(scenario, tmp_path / "vendor.ssp")
    read_ssd(str(ssp))
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = SSD_NAMESPACES
    conn = root.find(".//ssd:Connection[@startConnector='gap_A_vert_um']", ns)
    assert conn is not None and conn.get("endConnector") == "Y_mv"
    factor = float(_attr(conn, "ssc:LinearTransformation", "factor"))
    offset = float(_attr(conn, "ssc:LinearTransformation", "offset"))
    assert factor * 250.0 + offset == pytest.approx(0.0) and factor == pytest.approx(-1e-6)
    speed = _attr(root, ".//ssd:Component[@name='plant']//ssv:Parameter[@name='init_speed_rpm']/ssv:Real", "value")
    assert float(speed) == pytest.approx(500.0 * 60 / (2 * np.pi))


@pytest.mark.parametrize("change, message", [
    ({"Y_mv": {"variable": "gap_A_vert_um", "unit": "A"}},
     r"Y_mv \[A\] has dimension A, the FMU variable \[um\] has dimension m"),
    ({"Y_mv": {"variable": "gap_A_vert_um", "unit": "m", "sgn": -1}},
     r"unknown key 'sgn' in \[fmus.plant.map\] Y_mv; close matches: sign"),
    ({"Y_mv": {"variable": "gap_A_vert", "unit": "m"}}, "no variable 'gap_A_vert'; close matches: gap_A_vert_um"),
    ({"Y_mv": {"variable": "gap_A_vert_um", "unit": "m", "sign": 2}}, "sign must be 1 or -1"),
    ({"Y_mh": {"variable": "gap_A_vert_um", "unit": "m"}}, "already mapped as Y_mv"),
    ({"Y_mv": {"variable": "coil_A_lower_mA", "unit": "A"}, "i_vy_n": None},
     r"plant.Y_mv \(AcmeShaftPlant.coil_A_lower_mA\) is an input, but controller.Y_mv needs an output"),
    ({"Y_mv": {"variable": "gap_A_vert_um", "unit": "um", "sign": -1, "offset": 250.0}},
     r"connection plant.Y_mv -> controller.Y_mv: plant.Y_mv is in um, controller.Y_mv in m .*declare a mapping"),
])
def test_vendor_mapping_errors_say_what_does_not_fit(vendor_fmu: Path, fmu_dir: Path,
                                                     change: dict[str, Any], message: str) -> None:
    from orchestrator.errors import ScenarioError
    from orchestrator.scenario import scenario_from_dict

    raw = _vendor_raw(vendor_fmu)
    table = raw["fmus"]["plant"]["map"]
    for key, value in change.items():
        if value is None:
            del table[key]
        else:
            table[key] = value
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


def test_unmapped_unit_mismatch_is_refused(vendor_fmu: Path, fmu_dir: Path) -> None:
    from orchestrator.errors import ScenarioError
    from orchestrator.scenario import scenario_from_dict

    raw = _vendor_raw(vendor_fmu)
    del raw["fmus"]["plant"]["map"]["X"]
    raw["record"]["variables"].remove("plant.X")
    raw["connections"] = {"explicit": [["plant.axial_um", "controller.X"]]}
    with pytest.raises(ScenarioError, match=r"plant.axial_um is in um, controller.X in m \(factor 1e-06\)"):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


# ----------------------------------------------------------------------------- item 5: compliance
def _fmutool() -> Path:
    exe = Path(sys.executable).parent / "fmutool"
    found = exe if exe.is_file() else (Path(p) if (p := shutil.which("fmutool")) else None)
    if found is None:
        pytest.skip("fmutool (fmu-manipulation-toolbox, test extra) is not installed")
    return found


def _check_both(fmu: Path) -> tuple[list[str], subprocess.CompletedProcess[str]]:
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    done = subprocess.run([str(_fmutool()), "-input", str(fmu), "-check"], capture_output=True,
                          text=True, timeout=300, check=False)
    return problems, done


def test_every_built_fmu_passes_fmpy_validate_and_fmutool_check(fmu_paths: dict[str, Path],
                                                                 vendor_fmu: Path) -> None:
    assert set(fmu_paths) >= {"ShaftPlantCurrent", "ShaftPlantVoltage", "ShaftControllerCurrent",
                              "ShaftControllerVoltage"}
    for fmu in [*fmu_paths.values(), vendor_fmu]:
        problems, done = _check_both(fmu)
        assert problems == [], (fmu.name, problems)
        text = done.stdout + done.stderr
        assert done.returncode == 0 and "No semantic error" in text, (fmu.name, text[-2000:])


def test_compliance_checks_catch_a_broken_fmu(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    bad = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(fmu_paths["ShaftPlantCurrent"]) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="parameter"', b'causality="nonsense"', 1)
            zout.writestr(item, data)
    problems, done = _check_both(bad)
    assert problems and any("nonsense" in p for p in problems)
    assert done.returncode != 0 and "unknown causality 'nonsense'" in done.stdout + done.stderr


def test_mapping_transforms_compose_and_identity_is_free() -> None:
    from orchestrator.mapping import VariableMap, connection_transform, fmu_value

    gap = VariableMap("Y_mv", "gap_um", "m", "um", sign=-1.0, offset=250.0, scale=-1e6)
    coil = VariableMap("i_vy_p", "coil_mA", "A", "mA", scale=1e3)
    rename = VariableMap("omega", "speed", "rad/s", "rad/s")
    assert rename.is_identity and connection_transform(rename, None) is None
    assert connection_transform(None, rename) is None and connection_transform(None, None) is None
    assert gap.from_fmu(gap.to_fmu(-1.25e-4)) == pytest.approx(-1.25e-4, rel=1e-15)
    assert gap.to_fmu(-1e-4) == pytest.approx(350.0)        # 100 um below the centre, axis down
    transform = connection_transform(gap, None)                   # vendor output -> our input
    assert transform is not None
    a, b = transform
    assert a * 350.0 + b == pytest.approx(-1e-4, abs=1e-18)
    transform = connection_transform(None, coil)                  # our output -> vendor input
    assert transform is not None
    a, b = transform
    assert (a, b) == (1e3, 0.0)
    transform = connection_transform(gap, coil)                   # vendor -> vendor, composed
    assert transform is not None
    a, b = transform
    assert a * gap.to_fmu(2.0) + b == pytest.approx(coil.to_fmu(2.0))
    assert fmu_value({"Y_mv": gap}, "Y_mv", -1e-4) == pytest.approx(350.0)
    assert fmu_value({"Y_mv": gap}, "other", 7) == 7 and fmu_value({"omega": rename}, "omega", 3.0) == 3.0
