"""Tests of the provenance written with every run (orchestrator.provenance), ``--version`` and
``orchestrate plot RUN_DIR``.

One short run of the built-in ``fig2-mean`` (``--set controller.s0=600``, 10 ms) is shared by
the tests of this module; the round trip runs its resolved scenario file once more.
"""
from __future__ import annotations

import csv
import importlib.metadata
import json
import math
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io

from orchestrator import cli, provenance
from orchestrator.provenance import RunFiles, toml_dumps
from orchestrator.recorder import matlab_names, read_csv
from orchestrator.scenario import load_scenario, read_interface

NAME = "fig2-mean"
SETS = ["--set", "controller.s0=600", "--set", "scenario.stop_time=0.01"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> RunFiles:
    """``orchestrate run fig2-mean --set controller.s0=600 --set scenario.stop_time=0.01``."""
    out = tmp_path_factory.mktemp("prov")
    assert cli.main(["run", NAME, "--out", str(out), "--fmu-dir", str(fmu_dir), *SETS]) == 0
    return RunFiles.of(out / NAME, NAME)


def _prov(files: RunFiles) -> dict[str, Any]:
    return json.loads(files.provenance.read_text(encoding="utf-8"))


def test_set_value_is_in_resolved_scenario_and_provenance(run: RunFiles, fmu_dir: Path) -> None:
    for path in (run.csv, run.mat, run.units, run.scenario, run.provenance):
        assert path.is_file(), path
    resolved = tomllib.loads(run.scenario.read_text(encoding="utf-8"))
    assert resolved["fmus"]["controller"]["parameters"]["s0"] == 600.0
    assert resolved["scenario"]["stop_time"] == 0.01
    # everything else as in the built-in file (e.g. its trajectory, its metrics, its plot)
    builtin = load_scenario(NAME, fmu_dir)
    with Path(builtin.source).open("rb") as f:  # type: ignore[arg-type]
        raw = tomllib.load(f)
    assert resolved["fmus"]["controller"]["parameters"]["trajectory"] == \
        raw["fmus"]["controller"]["parameters"]["trajectory"]
    assert resolved["metrics"] == raw["metrics"] and resolved["plot"] == raw["plot"]

    prov = _prov(run)
    assert prov["scenario"]["overrides"] == {"scenario.stop_time": 0.01, "controller.s0": 600.0}
    assert prov["scenario"]["builtin"] == NAME
    assert prov["project"]["name"] == "maglev-shaft-fmi"
    assert prov["project"]["version"] == importlib.metadata.version("maglev-shaft-fmi")
    for inst in builtin.instances:
        entry = prov["fmus"][inst.name]
        iface = read_interface(inst.fmu)
        assert entry["file"] == inst.fmu.name
        assert entry["guid"] == iface.guid
        assert entry["model_sha256"] == iface.variables["model_sha256"].start
        listing = iface.variables["bundle_sha256"].start
        assert ";".join(f"{k}={v}" for k, v in entry["bundle_sha256"].items()) == listing
        assert {"maglev_shaft", "maglev_fmi"} <= set(entry["bundle_sha256"])
        assert len(entry["file_sha256"]) == 64
    # metrics.json points at the provenance
    metrics = json.loads((run.folder / f"{NAME}.metrics.json").read_text(encoding="utf-8"))
    assert metrics["run"]["provenance"] == run.provenance.name


def test_resolved_scenario_runs_again_to_the_same_bytes(run: RunFiles, fmu_dir: Path,
                                                        tmp_path: Path) -> None:
    assert cli.main(["run", str(run.scenario), "--out", str(tmp_path), "--fmu-dir",
                     str(fmu_dir)]) == 0
    again = RunFiles.of(tmp_path / NAME, NAME)
    assert again.csv.read_bytes() == run.csv.read_bytes()
    a, b = scipy.io.loadmat(str(run.mat)), scipy.io.loadmat(str(again.mat))
    for name in matlab_names(list(read_csv(run.csv))):
        np.testing.assert_array_equal(a[name], b[name])
    # its own resolved scenario is the same scenario again (no further changes)
    first = tomllib.loads(run.scenario.read_text(encoding="utf-8"))
    second = tomllib.loads(again.scenario.read_text(encoding="utf-8"))
    assert first == second
    assert _prov(again)["scenario"]["overrides"] == {}


def _read_units(path: Path) -> list[dict[str, str]]:
    try:
        import pandas as pd  # type: ignore[import-not-found]
    except ImportError:
        with path.open(encoding="utf-8", newline="") as f:
            return list(csv.DictReader(f))
    frame = pd.read_csv(path, keep_default_na=False)
    return frame.astype(str).to_dict("records")


def test_units_cover_every_column_in_csv_sidecar_and_mat(run: RunFiles) -> None:
    with run.csv.open(encoding="utf-8") as f:
        header = f.readline().rstrip("\n").split(",")
    rows = _read_units(run.units)
    assert [r["column"] for r in rows] == header
    assert set(rows[0]) == {"column", "unit", "description"}
    units = {r["column"]: r["unit"] for r in rows}
    assert units["time"] == "s" and units["plant.Y"] == "m" and units["controller.i_vy_p"] == "A"
    assert units["plant.P_loss"] == "W"
    assert provenance.read_units(run.units) == units
    assert [c["column"] for c in _prov(run)["columns"]] == header

    mat = scipy.io.loadmat(str(run.mat), squeeze_me=True)
    names = matlab_names(header)
    assert set(mat["units"].dtype.names) == set(names)
    for column, mname in zip(header, names, strict=True):
        assert str(mat["units"][mname]) == units[column]
        assert str(mat["columns"][mname]) == column


def test_version_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith("orchestrate (maglev-shaft-fmi) ")
    assert importlib.metadata.version("maglev-shaft-fmi") in out
    assert "\n" not in out


def test_version_without_git(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_git(*args: object, **kwargs: object) -> None:
        raise FileNotFoundError("git")

    provenance.git_revision.cache_clear()
    monkeypatch.setattr(subprocess, "run", no_git)
    try:
        assert provenance.git_revision() is None
        assert provenance.version_text() == \
            f"orchestrate (maglev-shaft-fmi) {importlib.metadata.version('maglev-shaft-fmi')}"
    finally:
        provenance.git_revision.cache_clear()


def test_plot_redraws_png_from_saved_results(run: RunFiles, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    png = run.folder / f"{NAME}.png"
    drawn_after_the_run = png.read_bytes()
    png.unlink()
    assert cli.main(["plot", str(run.folder)]) == 0
    assert capsys.readouterr().out.strip() == str(png)
    data = png.read_bytes()
    assert len(data) > 1000 and data.startswith(PNG_SIGNATURE)
    assert data == drawn_after_the_run  # the same figure: same layout, data, events and units

    # a folder that is not a run's result folder: one line, exit status 1
    (tmp_path / "x.csv").write_text("time\n0.0\n", encoding="utf-8")
    for folder in (tmp_path, tmp_path / "missing"):
        assert cli.main(["plot", str(folder)]) == 1
        err = capsys.readouterr().err.strip()
        assert err.startswith("orchestrate: error: ") and "\n" not in err
        assert "not a" in err and str(folder) in err
    assert not (tmp_path / "x.png").exists()


def test_toml_writer_round_trips_awkward_values() -> None:
    data: dict[str, Any] = {
        "scenario": {"name": "a b", "description": 'quote " back\\slash\ttab \x01 \x7f é 😀',
                     "stop_time": 0.1, "big": 1e300, "tiny": 5e-324, "n": -3, "on": True},
        "fmus": {"x": {"fmu": "/p/x.fmu", "parameters": {
            "trajectory": "{\n  \"Y\": 1\n}", "quoted": "a'''b\n", "ends": "x\n'",
            "inf": math.inf, "ninf": -math.inf}}},
        "connections": {"auto": False, "explicit": [["a.b", "c.d"]]},
        "events": [{"time": 0.0, "variable": "x.y", "value": 1}, {"time": 0.5, "variable": "x.y",
                                                                  "value": 2.5}],
        "metrics": {"phases": [["p", 0.0, 0.1]], "tracking": [{"name": "Y", "signal": "x.Y"}],
                    "mixed": [1, {"k": "v"}], "empty": {}, "odd key": 1},
    }
    text = toml_dumps(data, header=["first", ""])
    assert text.startswith("# first\n#\n")
    back = tomllib.loads(text)
    assert back == data
    with_nan = toml_dumps({"t": {"v": math.nan}})
    assert math.isnan(tomllib.loads(with_nan)["t"]["v"])
    with pytest.raises(TypeError):
        toml_dumps({"t": {"v": object()}})


def test_scenario_given_as_dict_is_written_out_and_runs_again(fmu_dir: Path, tmp_path: Path) -> None:
    from orchestrator.master import run_scenario
    from orchestrator.scenario import builtin_scenarios, scenario_from_dict

    with builtin_scenarios()[NAME].open("rb") as f:
        raw = tomllib.load(f)
    raw["scenario"]["stop_time"] = 0.005
    first = run_scenario(scenario_from_dict(raw, fmu_dir=fmu_dir), tmp_path / "a")
    files = RunFiles.of(tmp_path / "a" / NAME, NAME)
    assert first.provenance_path == files.provenance
    resolved = tomllib.loads(files.scenario.read_text(encoding="utf-8"))
    assert resolved["connections"]["auto"] is False  # every connection written out
    again = run_scenario(load_scenario(files.scenario, fmu_dir), tmp_path / "b")
    assert again.csv_path is not None and first.csv_path is not None
    assert again.csv_path.read_bytes() == first.csv_path.read_bytes()


def test_user_file_with_relative_fmu_path_runs_again_from_elsewhere(fmu_dir: Path,
                                                                   tmp_path: Path) -> None:
    import shutil

    from orchestrator.scenario import builtin_scenarios

    user = tmp_path / "user"
    (user / "fmus").mkdir(parents=True)
    for model in ("ShaftPlantCurrent", "ShaftControllerCurrent"):
        shutil.copy(fmu_dir / f"{model}.fmu", user / "fmus" / f"{model}.fmu")
    text = builtin_scenarios()[NAME].read_text(encoding="utf-8")
    text = text.replace('fmu = "ShaftPlantCurrent"', 'fmu = "fmus/ShaftPlantCurrent.fmu"')
    text = text.replace('fmu = "ShaftControllerCurrent"', 'fmu = "fmus/ShaftControllerCurrent.fmu"')
    (user / "mine.toml").write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["run", str(user / "mine.toml"), "--out", str(out), "--fmu-dir",
                     str(tmp_path / "nowhere"), "--set", "scenario.stop_time=0.005"]) == 0
    files = RunFiles.of(out / NAME, NAME)
    resolved = tomllib.loads(files.scenario.read_text(encoding="utf-8"))
    assert resolved["fmus"]["plant"]["fmu"] == str((user / "fmus" / "ShaftPlantCurrent.fmu").resolve())
    assert _prov(files)["scenario"]["builtin"] is None
    assert cli.main(["run", str(files.scenario), "--out", str(tmp_path / "again"), "--fmu-dir",
                     str(tmp_path / "nowhere")]) == 0
    assert (tmp_path / "again" / NAME / f"{NAME}.csv").read_bytes() == files.csv.read_bytes()
