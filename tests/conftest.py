"""Shared fixtures: FMUs built once per test session into a temporary folder."""
from __future__ import annotations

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
