"""Shared fixtures (FMUs built once per test session into a temporary folder) and the markers.

The tests are grouped by unit: ``tests/model``, ``tests/plant``, ``tests/controller`` (no FMU),
``tests/fmu`` (the built FMUs), ``tests/orchestrator`` and ``tests/interop`` (other FMI hosts).
Markers (registered in ``pyproject.toml``) are set here, so no test can miss them:

* ``fmu``: the test needs built FMUs (it uses one of the FMU fixtures below, or lives in
  ``tests/fmu`` or ``tests/interop``, whose tests build and load FMUs themselves);
* ``interop``: the test runs a foreign FMI host or tool (``tests/interop``);
* ``slow``: the tests that use a fixture costing tens of seconds (the whole paper report, the
  portable build, every FMU through every host) and, by hand (``@pytest.mark.slow``), the
  single tests that take longest.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parent
#: fixtures that build the project's FMUs
_FMU_FIXTURES = {"fmu_dir", "fmu_paths", "portable_fmu_dir"}
#: folders whose every test needs FMUs, and those whose tests run foreign hosts
_FMU_FOLDERS = {"fmu", "interop"}
_INTEROP_FOLDERS = {"interop"}
#: fixtures that cost tens of seconds each: the paper's runs, the portable build, the host matrix
_SLOW_FIXTURES = {"paper", "portable_fmu_dir", "host_runs"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test ``fmu``, ``interop`` and ``slow`` by the fixtures it uses and its folder."""
    for item in items:
        try:
            folder = item.path.resolve().relative_to(_TESTS).parts[0]
        except ValueError:
            folder = ""
        if folder in _FMU_FOLDERS or _FMU_FIXTURES.intersection(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.fmu)
        if folder in _INTEROP_FOLDERS:
            item.add_marker(pytest.mark.interop)
        if _SLOW_FIXTURES.intersection(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding every FMU of the project, built from this checkout."""
    from orchestrator.fmu_build.build import build_fmus

    out = tmp_path_factory.mktemp("fmu")
    build_fmus(out)
    return out


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir: Path) -> dict[str, Path]:
    """``{model name: path of the built .fmu}``."""
    return {p.stem: p for p in sorted(fmu_dir.glob("*.fmu"))}


@pytest.fixture(scope="session")
def portable_fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The current plant and controller built with ``--portable`` (numpy, numba, llvmlite inside)."""
    from orchestrator.fmu_build.build import build_fmus

    out = tmp_path_factory.mktemp("fmu_portable")
    build_fmus(out, ["ShaftPlantCurrent", "ShaftControllerCurrent"], portable=True)
    return out


@pytest.fixture(scope="session")
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``tests/c_host/fmu_host.c`` compiled with the system C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) on this machine: the C host test needs one")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    source = Path(__file__).resolve().parent / "c_host" / "fmu_host.c"
    subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Werror", "-o", str(exe), str(source), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe
