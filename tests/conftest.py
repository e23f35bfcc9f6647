"""Shared fixtures: FMUs built once per test session into a temporary folder."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding every FMU of the project, built from this checkout."""
    from orchestrator.build import build_fmus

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
    from orchestrator.build import build_fmus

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
