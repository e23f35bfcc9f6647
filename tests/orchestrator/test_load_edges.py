"""The orchestrator's own edges, checked at load, each with one line: integers in the range of
their FMI type and within the FMU's declared ``min``/``max``, ``[metrics]`` fully typed, FMU
archives safe to extract, builds staged, one run per result folder."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator.errors import ScenarioError
from orchestrator.fmu_interface import VariableInfo, coerce_value
from orchestrator.metrics import validate_metrics_spec

# ----------------------------------------------------------------------------- integers

_N_SUB = VariableInfo(name="n_sub", value_reference=41, type="Integer", causality="parameter",
                      variability="fixed", start="11")


@pytest.mark.parametrize("given", ["4294967307", 2147483648, "2147483648", -2147483649,
                                   "99999999999999999999", 4294967307.0])
def test_integers_outside_fmi2_range_are_refused(given: object) -> None:
    """fmi2Integer is a C int: a value outside -2^31 ... 2^31-1 would wrap (4294967307 -> 11)."""
    with pytest.raises(ScenarioError) as err:
        coerce_value(_N_SUB, given, "--set controller.n_sub=x")
    text = str(err.value)
    assert "\n" not in text and text.startswith("--set controller.n_sub=x: ")
    assert "outside the range of Integer variable n_sub (-2147483648 ... 2147483647)" in text


def test_integers_at_the_range_ends_and_integral_floats() -> None:
    assert coerce_value(_N_SUB, "2147483647", "k") == 2147483647
    assert coerce_value(_N_SUB, -2147483648, "k") == -2147483648
    assert coerce_value(_N_SUB, 1e8, "k") == 100_000_000            # TOML float 1e8: integral
    assert coerce_value(_N_SUB, "1e8", "k") == 100_000_000
    assert coerce_value(_N_SUB, " 12 ", "k") == 12
    for bad in (1.5, "1.5", "eleven", True):
        with pytest.raises(ScenarioError, match="cannot take"):
            coerce_value(_N_SUB, bad, "k")


def test_declared_min_and_max_are_checked() -> None:
    var = VariableInfo(name="n_sub", value_reference=41, type="Integer", causality="parameter",
                       variability="fixed", start="11", min="1", max="1000")
    assert coerce_value(var, "1000", "k") == 1000
    for bad in (0, "1001", 1e8):
        with pytest.raises(ScenarioError) as err:
            coerce_value(var, bad, "--set controller.n_sub")
        assert str(err.value) == (f"--set controller.n_sub: {bad!r} is outside the declared range of "
                                  "n_sub (min ... max = 1 ... 1000)")
    real = VariableInfo(name="m", value_reference=1, type="Real", causality="parameter",
                        variability="fixed", start="4.8", unit="kg", min="0.1")
    assert coerce_value(real, "5", "k") == 5.0
    expected = "'-1' is outside the declared range of m (min ... max = 0.1 ... inf kg)"
    with pytest.raises(ScenarioError, match=re.escape(expected)):
        coerce_value(real, "-1", "k")


def _with_xml(src: Path, dest: Path, edit) -> Path:  # a str -> str function
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
    return dest


def test_set_and_scenario_integers_out_of_range_at_load(fmu_dir: Path, tmp_path: Path) -> None:
    """``--set`` and a scenario file: one line naming the key, before anything runs; the FMU's
    declared ``max`` (here added to a copy of the controller) checked the same way."""
    from orchestrator.scenario import load_scenario

    for value in ("4294967307", "2147483648", "99999999999999999999"):
        with pytest.raises(ScenarioError) as err:
            load_scenario("fig2-mean", fmu_dir, {"controller.n_sub": value})
        assert "\n" not in str(err.value)
        assert f"--set controller.n_sub={value}: '{value}' is outside the range" in str(err.value)
    sc = load_scenario("fig2-mean", fmu_dir, {"controller.n_sub": "10000"})   # the declared max
    assert sc.instance("controller").parameters["n_sub"] == 10000

    folder = tmp_path / "fmu"
    folder.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):
        (folder / fmu.name).write_bytes(fmu.read_bytes())
    _with_xml(fmu_dir / "ShaftControllerCurrent.fmu", folder / "ShaftControllerCurrent.fmu",
              lambda xml: re.sub(r'(name="n_sub".*?<Integer)([^>/]*)',
                                 lambda m: m.group(1) + re.sub(r'\s(min|max)="[^"]*"', "", m.group(2))
                                 + ' min="2" max="64"', xml, count=1, flags=re.S))
    with pytest.raises(ScenarioError, match=r"--set controller.n_sub=65: '65' is outside the declared "
                                            r"range of n_sub \(min \.\.\. max = 2 \.\.\. 64\)"):
        load_scenario("fig2-mean", folder, {"controller.n_sub": "65"})
    scenario = tmp_path / "s.toml"
    text = (Path(__file__).resolve().parents[2] / "orchestrator" / "scenarios" / "fig2-mean.toml").read_text()
    for value, message in (("4294967307", "outside the range of Integer"), ("1e8", "outside the declared range"),
                           ("1.5", "cannot take float 1.5")):
        patched = re.sub(r"^n_sub = 11$", f"n_sub = {value}", text, count=1, flags=re.M)
        assert patched != text, "fig2-mean.toml sets no n_sub = 11"
        scenario.write_text(patched)
        with pytest.raises(ScenarioError) as err:
            load_scenario(scenario, folder)
        assert "n_sub" in str(err.value) and message in str(err.value) and "\n" not in str(err.value)


# ----------------------------------------------------------------------------- metrics

_COLS = ["time", "plant.Y", "controller.Y_ref"]


@pytest.mark.parametrize("spec, message", [
    ({"sample_period": 0}, "sample_period = 0 must be a finite number > 0"),
    ({"sample_period": -1e-3}, "sample_period = -0.001 must be a finite number > 0"),
    ({"sample_period": float("inf")}, "must be a finite number > 0"),
    ({"sample_period": "1ms"}, "sample_period = '1ms' must be a finite number > 0"),
    ({"sample_period": True}, "must be a finite number > 0"),
    ({"sample_period": 1e9}, "sample_period = 1e+09 s is longer than the run (stop_time 0.1 s)"),
    ({"phases": "all"}, "phases must be an array"),
    ({"phases": [["a", 0.0, "end"]]}, "must be [name, start, stop] with finite numbers"),
    ({"phases": [["a", 0.0, float("nan")]]}, "must be [name, start, stop] with finite numbers"),
    ({"tracking": {"signal": "plant.Y"}}, "tracking must be an array of tables"),
    ({"tracking": [{"name": 3, "signal": "plant.Y", "reference": "controller.Y_ref"}]}, "name must be a string"),
    ({"orbit": [{"signals": "plant.Y", "references": []}]}, "signals must be an array of column names"),
    ({"excursion": [{"signal": "plant.Y", "reference": "controller.Y_ref", "threshold": 0}]},
     "threshold = 0 must be a finite number > 0"),
    ({"excursion": [{"signal": "plant.Y", "reference": "controller.Y_ref", "after": "soon"}]},
     "after = 'soon' must be a finite number >= 0"),
    ({"jitter": [{"signals": ["plant.Y"], "windows": [[0.05, 0.01]]}]}, "stop > start"),
    ({"health": ["plant.Y"]}, "[metrics.health] must be a table"),
    ({"coils": {"currents": "plant.Y"}}, "currents must be an array of column names"),
    ({"sample_perod": 1e-3}, "unknown key 'sample_perod' in [metrics]"),
])
def test_metrics_table_fully_validated(spec: dict, message: str) -> None:
    with pytest.raises(ScenarioError) as err:
        validate_metrics_spec(spec, _COLS, 0.1)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_metrics_settable_with_set(fmu_dir: Path) -> None:
    """``--set metrics.sample_period`` / ``metrics.phases`` as sweeps allow; checked at load."""
    from orchestrator.scenario import load_scenario

    sc = load_scenario("fig2-mean", fmu_dir, {"metrics.sample_period": "0.002",
                                              "metrics.phases": '[["start", 0.0, 0.01]]'})
    assert sc.metrics["sample_period"] == 0.002 and sc.metrics["phases"] == [["start", 0.0, 0.01]]
    for key, value, message in (("metrics.sample_period", "1e9", "longer than the run"),
                                ("metrics.sample_period", "0", "must be a finite number > 0"),
                                ("metrics.tracking", "1", "metrics.tracking cannot be set"),
                                ("metrics.phases", "[[", "is not a number or a TOML array")):
        with pytest.raises(ScenarioError, match=re.escape(message)):
            load_scenario("fig2-mean", fmu_dir, {key: value})


# ----------------------------------------------------------------------------- archives

def _zip(path: Path, entries: dict[str, bytes], link: str | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
        if link is not None:
            info = zipfile.ZipInfo(link)
            info.external_attr = (0o120777 << 16)
            z.writestr(info, "/etc/passwd")
    return path


@pytest.mark.parametrize("entries, link, message", [
    ({"modelDescription.xml": b"<x/>", "../evil.txt": b"x"}, None, "entry '../evil.txt' has a '..' part"),
    ({"modelDescription.xml": b"<x/>", "resources/../../evil.txt": b"x"}, None, "has a '..' part"),
    ({"modelDescription.xml": b"<x/>", "/tmp/evil.txt": b"x"}, None, "entry '/tmp/evil.txt' is an absolute path"),
    ({"modelDescription.xml": b"<x/>", "C:/evil.txt": b"x"}, None, "is an absolute path"),
    ({"modelDescription.xml": b"<x/>"}, "resources/link", "entry 'resources/link' is a symbolic link"),
])
def test_unsafe_archives_refused_before_extraction(tmp_path: Path, entries: dict[str, bytes],
                                                   link: str | None, message: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``orchestrate check`` and ``run --fmu-dir`` (through the interface reader): one line,
    nothing extracted anywhere."""
    from orchestrator.archives import ArchiveError, check_archive
    from orchestrator.cli import main
    from orchestrator.fmu_interface import read_interface

    fmu = _zip(tmp_path / "ShaftPlantCurrent.fmu", entries, link)
    with pytest.raises(ArchiveError, match=re.escape(message)):
        check_archive(fmu)
    with pytest.raises(ScenarioError, match=re.escape(message)):
        read_interface(fmu)
    assert main(["check", str(fmu)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "evil.txt").exists() and not Path("/tmp/evil.txt").exists()


def test_oversized_archive_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """More than the bound unpacked (the bound lowered here to 1 MB; it is 2 GiB): refused by
    ``run --fmu-dir`` with one line, before the FMU is extracted."""
    import orchestrator.archives as archives
    from orchestrator.cli import main

    assert archives.MAX_UNPACKED_BYTES == 2 * 1024 ** 3
    monkeypatch.setattr(archives, "MAX_UNPACKED_BYTES", 10 ** 6)
    folder = tmp_path / "fmu"
    folder.mkdir()
    with zipfile.ZipFile(folder / "ShaftPlantCurrent.fmu", "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", b"<x/>")
        z.writestr("resources/zeros.bin", bytes(2 * 10 ** 6))
    assert main(["run", "fig2-mean", "--fmu-dir", str(folder), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unpacks to more than" in err[0] and "zeros.bin" in err[0], err


# ----------------------------------------------------------------------------- build staging

_KILLED_BUILD = r"""
import sys, time
from pathlib import Path
import orchestrator.fmu_build.build as build
import orchestrator.fmu_build.jitcache as jitcache
jitcache.kernel_cache = lambda packages, uncached: None
def fake(spec, out_dir, **kw):
    path = Path(out_dir) / f"{spec.model_name}.fmu"
    path.write_bytes(b"new")
    print(path, flush=True)
    if spec.model_name == sys.argv[2]:
        time.sleep(600)
    return path
build.build_fmu = fake
build.build_fmus(Path(sys.argv[1]))
"""


@pytest.mark.parametrize("other_files", [False, True], ids=["fmu-folder", "folder-with-other-files"])
def test_killed_build_leaves_the_old_fmus(tmp_path: Path, other_files: bool) -> None:
    """A build killed (SIGKILL) after writing some FMUs: the folder holds the old set, unchanged;
    a finished build the new set; no staging folder is left in the output folder."""
    from orchestrator.fmu_build.build import FMU_SPECS

    out = tmp_path / "fmu"
    out.mkdir()
    for spec in FMU_SPECS:
        (out / f"{spec.model_name}.fmu").write_bytes(b"old")
    if other_files:
        (out / "notes.txt").write_text("mine")
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_BUILD, str(out), FMU_SPECS[2].model_name],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    written = [proc.stdout.readline().strip() for _ in range(3)]
    assert all(Path(w).read_bytes() == b"new" for w in written)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert {p.name: p.read_bytes() for p in out.glob("*.fmu")} == {f"{s.model_name}.fmu": b"old" for s in FMU_SPECS}
    assert all(not Path(w).is_relative_to(out) for w in written)

    done = subprocess.run([sys.executable, "-c", _KILLED_BUILD, str(out), "none"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert {p.name: p.read_bytes() for p in out.glob("*.fmu")} == {f"{s.model_name}.fmu": b"new" for s in FMU_SPECS}
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{s.model_name}.fmu" for s in FMU_SPECS]
                                                           + (["notes.txt"] if other_files else []))


def test_partial_build_keeps_the_fmus_not_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``build --fmu X`` into the FMU folder: X replaced, the others kept as they were."""
    import orchestrator.fmu_build.build as build
    import orchestrator.fmu_build.jitcache as jitcache

    out = tmp_path / "fmu"
    out.mkdir()
    for spec in build.FMU_SPECS:
        (out / f"{spec.model_name}.fmu").write_bytes(b"old")

    def fake(spec: build.FmuSpec, out_dir: Path, **kw: object) -> Path:
        path = Path(out_dir) / f"{spec.model_name}.fmu"
        path.write_bytes(b"new")
        return path

    monkeypatch.setattr(jitcache, "kernel_cache", lambda packages, uncached: None)
    monkeypatch.setattr(build, "build_fmu", fake)
    assert build.build_fmus(out, ["ShaftPlantVoltage"]) == [out / "ShaftPlantVoltage.fmu"]
    assert {p.name: p.read_bytes() for p in out.glob("*.fmu")} == {
        f"{s.model_name}.fmu": b"new" if s.model_name == "ShaftPlantVoltage" else b"old" for s in build.FMU_SPECS}
    assert [p.name for p in tmp_path.iterdir()] == ["fmu"]


# ----------------------------------------------------------------------------- one run per --out

_HOLD = r"""
import sys, time
from pathlib import Path
from orchestrator.results import writer_lock
with writer_lock(Path(sys.argv[1])):
    print("holding", flush=True)
    time.sleep(600)
"""


def test_second_run_into_the_same_out_is_refused(fmu_dir: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """While another process writes ``<out>/fig2-mean/``, ``orchestrate run`` into that ``--out``
    says so in one line (exit 1) and touches nothing; once it is gone, the run goes ahead."""
    from orchestrator.cli import main

    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(out / "fig2-mean")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "holding"
        args = ["run", "fig2-mean", "--set", "scenario.stop_time=0.01", "--fmu-dir", str(fmu_dir), "--out", str(out)]
        assert main(args) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"another run (process {holder.pid}) is writing these results now" in err[0], err
        assert not (out / "fig2-mean").exists()
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    assert main(args) == 0
    assert (out / "fig2-mean" / "fig2-mean.csv").is_file()
