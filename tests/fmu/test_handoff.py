"""FMUs handed to a colleague: no code from outside the FMU and the host's
interpreter, a portable build that needs only the Python runtime, and a readable reason when an
FMU cannot start."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
import venv
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.fmu_build.embedding import HostSupport, boot_module_name, host_files

#: A plain FMPy script: plant and controller one after the other in one process (each
#: ``simulate_fmu`` extracts and deletes its folder), then the plant fed the controller's hover
#: currents; prints JSON with the final values and where numba was imported from.
_SCRIPT = textwrap.dedent("""
    import json, sys
    import fmpy
    folder = sys.argv[1]
    ctl = fmpy.simulate_fmu(folder + "/ShaftControllerCurrent.fmu", stop_time=0.01, step_size=1e-3)
    currents = {n: float(ctl[n][-1]) for n in ctl.dtype.names if n.startswith("i_")}
    plant = fmpy.simulate_fmu(folder + "/ShaftPlantCurrent.fmu", stop_time=0.01, step_size=1e-3,
                              start_values=currents)
    numba = sys.modules.get("numba")
    print(json.dumps({"i_vy_p": float(ctl["i_vy_p"][-1]), "Y": float(plant["Y"][-1]),
                      "numba": getattr(numba, "__file__", None), "prefix": sys.prefix}))
""")


def _run_script(python: Path, folder: Path, cwd: Path) -> dict[str, Any]:
    script = cwd / "handoff.py"
    script.write_text(_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    done = subprocess.run([str(python), str(script), str(folder)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_fmus_record_no_path_of_the_building_environment(fmu_paths: dict[str, Path],
                                                          portable_fmu_dir: Path) -> None:
    """Neither build names the building environment in any Python source or in the XML."""
    needles = {sys.prefix.encode(), os.path.realpath(sys.prefix).encode()}
    for fmu in [*fmu_paths.values(), *sorted(portable_fmu_dir.glob("*.fmu"))]:
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                if name.endswith((".py", ".xml", ".txt")) and "/site-packages/" not in name:
                    data = z.read(name)
                    assert not any(n in data for n in needles), f"{fmu.name}:{name}"


def test_portable_fmus_run_where_only_fmpy_is_installed(portable_fmu_dir: Path, fmu_dir: Path,
                                                        tmp_path: Path) -> None:
    """The hand-off: a fresh environment with only fmpy (and what fmpy needs), the FMUs copied
    into another folder, two FMUs in one process; the results equal the building environment's."""
    import fmpy

    env_dir = tmp_path / "colleague-env"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    done = subprocess.run([str(python), "-m", "pip", "install", "--quiet", f"fmpy=={fmpy.__version__}"],
                          capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    check = subprocess.run([str(python), "-c", "import numba"], capture_output=True, text=True, check=False)
    assert check.returncode != 0, "the colleague's environment must not have numba"
    handed = tmp_path / "handed-over"
    handed.mkdir()
    for fmu in portable_fmu_dir.glob("*.fmu"):
        (handed / fmu.name).write_bytes(fmu.read_bytes())
    theirs = _run_script(python, handed, tmp_path)
    ours = _run_script(Path(sys.executable), fmu_dir, tmp_path)
    assert theirs["prefix"] == str(env_dir)
    numba_file = str(theirs["numba"])
    assert "/resources/site-packages/numba/" in numba_file, numba_file   # from the FMU itself
    assert 1.0 < float(theirs["i_vy_p"]) < 3.0                            # a hover current
    np.testing.assert_allclose(float(theirs["i_vy_p"]), float(ours["i_vy_p"]), rtol=1e-12)
    np.testing.assert_allclose(float(theirs["Y"]), float(ours["Y"]), rtol=1e-9, atol=1e-15)


def _boot_folder(tmp: Path, site_dirs: tuple[str, ...], record: bool) -> Path:
    """A resources/ folder with the boot module of a small slave that reports ``sys.path``."""
    res = tmp / "resources"
    res.mkdir()
    (res / "probe_slave.py").write_text(textwrap.dedent("""
        import sys
        from pythonfmu import Fmi2Slave
        try:
            import planted_probe   # only in the recorded folder
            PLANTED = True
        except ImportError:
            PLANTED = False
        PATH = list(sys.path)

        class ProbeSlave(Fmi2Slave):
            pass
    """))
    support = HostSupport(libpython=None, patchelf=None, site_dirs=site_dirs,
                          python_version=(sys.version_info[0], sys.version_info[1]))
    for name, data in host_files("Probe", "probe_slave", "ProbeSlave", support,
                                 build_site_packages=record).items():
        (tmp / name).write_bytes(data)
    return res


def _probe(res: Path) -> dict[str, Any]:
    code = (f"import sys, json; sys.path.insert(0, {str(res)!r}); import {boot_module_name('probe_slave')} as b; "
            "import probe_slave as p; print(json.dumps({'planted': p.PLANTED, 'path': p.PATH, "
            "'cls': b.FMU_SLAVE_CLASS.__name__}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


def _plant(folder: Path) -> None:
    folder.mkdir(parents=True)
    (folder / "planted_probe.py").write_text("raise SystemExit('planted code ran')\n")


def _safe_chain(path: Path) -> bool:
    """Independent check: ``path`` and its parents owned by root or us, writable by nobody else."""
    for p in [path, *path.parents]:
        st = p.stat()
        if st.st_uid not in (0, os.getuid()) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return False
    return True


def test_a_module_planted_at_a_recorded_path_is_not_imported(tmp_path: Path) -> None:
    """Default build: a folder of the building environment is never put on ``sys.path``."""
    planted = tmp_path / "old-env" / "site-packages"
    _plant(planted)
    found = _probe(_boot_folder(tmp_path, (str(planted),), record=False))
    assert found["planted"] is False and str(planted) not in found["path"]
    assert found["cls"] == "ProbeSlave"


def test_recorded_paths_are_used_only_where_safe_and_last(tmp_path: Path) -> None:
    """``--build-site-packages``: a folder writable by others is ignored; a safe one goes last."""
    shared = tmp_path / "shared" / "site-packages"
    _plant(shared)
    shared.chmod(0o777)
    (tmp_path / "a").mkdir()
    found = _probe(_boot_folder(tmp_path / "a", (str(shared),), record=True))
    assert found["planted"] is False and str(shared) not in found["path"]

    home_dir = Path.home() / f".maglev-test-{os.getpid()}"
    safe = home_dir / "site-packages"
    try:
        safe.parent.mkdir(mode=0o755)
        safe.mkdir(mode=0o755)
        (safe / "planted_probe.py").write_text("VALUE = 1\n")
        (tmp_path / "b").mkdir()
        found = _probe(_boot_folder(tmp_path / "b", (str(safe),), record=True))
        if _safe_chain(safe):
            assert found["planted"] is True
            path = [str(p) for p in found["path"]]   # type: ignore[union-attr]
            assert path.index(str(safe)) > max(i for i, p in enumerate(path) if p.endswith("site-packages")
                                                and p != str(safe))
        else:
            assert found["planted"] is False
    finally:
        for p in sorted(home_dir.rglob("*"), reverse=True):
            p.unlink() if p.is_file() else p.rmdir()
        if home_dir.exists():
            home_dir.rmdir()


def test_a_missing_module_is_reported_without_debug_logging(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """An FMU whose import fails tells, with FMPy's default settings, what is missing and what
    to install (here a bundled module needs a package that does not exist)."""
    src = fmu_paths["ShaftPlantCurrent"]
    broken = tmp_path / "ShaftPlantCurrent.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(broken, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "resources/maglev_plant/simulator.py":
                data = data.replace(b"import numpy as np\n", b"import numpy as np\nimport no_such_package_xyz\n", 1)
            zout.writestr(info, data)
    code = ("import fmpy\ntry:\n    fmpy.simulate_fmu(%r, stop_time=0.01, step_size=1e-3)\n"
            "except Exception as exc:\n    print('failed:', exc)\n" % str(broken))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    text = done.stdout + done.stderr
    assert "failed:" in done.stdout
    assert "No module named 'no_such_package_xyz'" in text, text[-2000:]
    assert "pip install no_such_package_xyz" in text and "ShaftPlantCurrent" in text


def test_check_tells_a_portable_fmu_from_a_default_one(fmu_paths: dict[str, Path], portable_fmu_dir: Path) -> None:
    """``orchestrate check``: the portable FMU runs where only the standard library is importable;
    the default one does not, and the report names numpy."""
    from orchestrator.cli import main
    from orchestrator.fmu_build.handoff import check_fmu

    default = check_fmu(fmu_paths["ShaftControllerCurrent"])
    assert not default.portable and default.python_version == sys.version_info[:2]
    assert default.problems == [] and not default.runs_alone and not default.ok
    assert "No module named 'numpy'" in default.summary()
    portable = check_fmu(portable_fmu_dir / "ShaftControllerCurrent.fmu")
    assert portable.portable and portable.recorded_folders == ()
    assert portable.ok, portable.run_log[-2000:]
    assert main(["check", str(portable_fmu_dir / "ShaftPlantCurrent.fmu")]) == 0
    assert main(["check", str(fmu_paths["ShaftPlantCurrent"])]) == 1


def test_check_names_platform_python_and_portability(fmu_paths: dict[str, Path]) -> None:
    """``orchestrate check`` says which platform(s) the FMU has binaries for (only the one it
    was built and tested for: no win64 binary of PythonFMU's), its Python version and whether
    it is portable."""
    from orchestrator.fmu_build.handoff import check_fmu

    for model, fmu in fmu_paths.items():
        with zipfile.ZipFile(fmu) as z:
            assert {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")} == {"linux64"}, model
    report = check_fmu(fmu_paths["ShaftPlantCurrent"])
    assert report.platforms == ("linux64",)
    head = report.summary().splitlines()[0]
    assert head.startswith("ShaftPlantCurrent.fmu: ")
    assert (f"platform linux64, built for Python {sys.version_info[0]}.{sys.version_info[1]}, not portable"
            in head), head
