"""Tests of the FMU build (orchestrator.fmu_build.build): reproducibility, units, bundled model."""
from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

import maglev_shaft
from orchestrator.fmu_build.build import BuildError, build_fmus

ROOT = Path(__file__).resolve().parents[2]

#: SI exponents (kg, m, s, A, rad) of the units the plant uses, derived by hand.
SI = {
    "1": {}, "m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1}, "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},            # W / A
    "V.s": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},          # V / A
    "W": {"kg": 1, "m": 2, "s": -3},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N.m2/A2": {"kg": 1, "m": 3, "s": -2, "A": -2},      # k of F = k i^2 / gap^2
    "Hz": {"s": -1}, "m2": {"m": 2},                     # PWM and filter frequencies, pole face area
    "T": {"kg": 1, "s": -2, "A": -1},                    # N / (A m): the saturation flux density
    "m/Hz0.5": {},                                       # noise density m s^(1/2): no integer exponents
}


@pytest.fixture(scope="module")
def two_builds(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    a = build_fmus(tmp_path_factory.mktemp("build_a"), names=["ShaftPlantCurrent"])
    b = build_fmus(tmp_path_factory.mktemp("build_b"), names=["ShaftPlantCurrent"])
    assert [p.name for p in a] == [p.name for p in b] == ["ShaftPlantCurrent.fmu"]
    return a[0], b[0]


def test_build_is_byte_reproducible(two_builds: tuple[Path, Path], fmu_paths: dict[str, Path]) -> None:
    a, b = two_builds
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() == fmu_paths["ShaftPlantCurrent"].read_bytes()


def _model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("model", ["ShaftPlantCurrent", "ShaftPlantVoltage"])
def test_unit_definitions_cover_every_unit(fmu_paths: dict[str, Path], model: str) -> None:
    root = _model_description(fmu_paths[model])
    used = set()
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit"), sv.get("name")
            used.add(real.get("unit"))
    defs = root.find("UnitDefinitions")
    assert defs is not None
    defined = {}
    for u in defs.findall("Unit"):
        base = u.find("BaseUnit")
        exps = {} if base is None else {k: int(v) for k, v in base.attrib.items() if k != "factor"}
        defined[u.get("name")] = exps
        if base is not None:
            assert float(base.get("factor", "1")) == 1.0
    assert used <= set(defined)
    for unit in used:
        assert defined[unit] == SI[unit], unit
    # the schema order: UnitDefinitions right after CoSimulation
    tags = [c.tag for c in root]
    assert tags.index("UnitDefinitions") == tags.index("CoSimulation") + 1


def test_model_hash_and_bundled_sources(fmu_paths: dict[str, Path]) -> None:
    for model in ("ShaftPlantCurrent", "ShaftPlantVoltage"):
        fmu = fmu_paths[model]
        root = _model_description(fmu)
        sv = next(s for s in root.iter("ScalarVariable") if s.get("name") == "model_sha256")
        string = sv.find("String")
        assert string is not None and string.get("start") == maglev_shaft.MODEL_SHA256
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            assert "resources/maglev_shaft/model.py" in names
            for pkg, folder in (("maglev_shaft", "models/maglev_shaft"), ("maglev_fmi", "models/maglev_fmi"),
                                ("maglev_plant", "plant_fmu/maglev_plant")):
                for src in sorted((ROOT / folder).glob("*.py")):
                    assert z.read(f"resources/{pkg}/{src.name}") == src.read_bytes(), src
            assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
            # the documented fingerprint (sorted file names + contents) of the bundled model
            h = hashlib.sha256()
            for n in sorted(n for n in names if n.startswith("resources/maglev_shaft/") and n.endswith(".py")):
                h.update(n.rsplit("/", 1)[1].encode())
                h.update(z.read(n).replace(b"\r\n", b"\n"))
            assert h.hexdigest() == maglev_shaft.MODEL_SHA256


def test_unknown_fmu_name_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BuildError, match="NoSuchFmu"):
        build_fmus(tmp_path, names=["NoSuchFmu"])
    assert not list(tmp_path.glob("*.fmu"))
