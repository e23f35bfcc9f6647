"""The scripts of ``examples/`` run as a user runs them: fresh processes, started from another
folder than the checkout, on the FMUs of this session (so the examples cannot rot).

* ``fmpy_closed_loop.py`` (plain FMPy, Jacobi at Ta/10) gives the largest tracking error of
  ``orchestrate run fig2-mean`` (computed here by the master, not copied), writes its figure.
* ``vendor_plant/``: the vendor FMU is built next to the script, ``orchestrate run`` of the
  example scenario works from any folder, and ``compare_plants.py`` prints the measured
  difference of the vendor plant against ours and exits 0 within 5 nm.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def _python(script: Path, *args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout)


def test_fmpy_example_reproduces_fig2_mean(fmu_dir: Path, tmp_path: Path) -> None:
    from orchestrator.paper.analysis import run_and_analyse

    done = _python(EXAMPLES / "fmpy_closed_loop.py", "--fmu-dir", str(fmu_dir), "--out", "fig2.png",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    m = re.search(r"max \|Y - Y_ref\| = ([0-9.]+) µm", done.stdout)
    assert m, done.stdout
    assert (tmp_path / "fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same loop through orchestrate's master
    ours = run_and_analyse("fig2-mean", tmp_path / "results", fmu_dir, {})
    expected = ours.metrics["tracking_Y"]["all"]["max_abs_error_m"] * 1e6
    assert float(m.group(1)) == pytest.approx(expected, abs=0.006)       # printed to 0.01 µm
    assert 5.0 < expected < 30.0                                          # it tracked (about 12 µm)


def test_fmpy_example_says_where_the_fmus_are_missing(tmp_path: Path) -> None:
    done = _python(EXAMPLES / "fmpy_closed_loop.py", "--fmu-dir", str(tmp_path), cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"fmpy_closed_loop: error: ShaftPlantCurrent.fmu, ShaftControllerCurrent.fmu not in {tmp_path} "
        "(run `orchestrate build`, or pass --fmu-dir)"]


@pytest.fixture(scope="module")
def vendor_example(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of ``examples/vendor_plant`` (its scripts find the checkout from their own
    path, so the copy sits in a checkout-like tree) with the vendor FMU built by its script
    from an unrelated folder."""
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 is in the test extra")
    tree = tmp_path_factory.mktemp("checkout")
    (tree / "tests" / "vendor_plant").mkdir(parents=True)
    shutil.copy2(ROOT / "tests" / "vendor_plant" / "acme_shaft_plant.py", tree / "tests" / "vendor_plant")
    folder = tree / "examples" / "vendor_plant"
    shutil.copytree(EXAMPLES / "vendor_plant", folder, ignore=shutil.ignore_patterns("vendor", "__pycache__"))
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    done = _python(folder / "build_vendor_fmu.py", cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip().splitlines()[-1]) == folder / "vendor" / "AcmeShaft.fmu"
    assert not list(elsewhere.iterdir())                  # nothing written where it was started
    return folder


def test_vendor_example_scenario_runs_from_any_folder(vendor_example: Path, fmu_dir: Path,
                                                      tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run",
                           str(vendor_example / "acme-step.toml"), "--out", "out", "--fmu-dir", str(fmu_dir)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1].startswith("acme-step: ok")
    assert (tmp_path / "out" / "acme-step" / "acme-step.csv").is_file()


def test_vendor_comparison_prints_the_measured_difference(vendor_example: Path, fmu_dir: Path,
                                                          tmp_path: Path) -> None:
    done = _python(vendor_example / "compare_plants.py", "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    last = done.stdout.strip().splitlines()[-1]
    m = re.fullmatch(r"vendor plant vs ShaftPlantCurrent: max \|dY\| = (\S+) m \(within 5e-09 m\)", last)
    assert m, last
    assert float(m.group(1)) < 5e-9
    # a tolerance below the measured difference fails, with the same line saying so
    tight = float(m.group(1)) / 2 if float(m.group(1)) > 0 else -1.0
    done = _python(vendor_example / "compare_plants.py", "--fmu-dir", str(fmu_dir), "--tolerance",
                   repr(tight), cwd=tmp_path)
    assert done.returncode == 1 and "ABOVE" in done.stdout


def test_vendor_example_scenario_is_the_one_in_the_docs() -> None:
    text = (ROOT / "docs" / "importing.md").read_text(encoding="utf-8")
    section = text.split("## 6. ", 1)[1].split("\n## 7. ", 1)[0]
    block = re.findall(r"```toml\n(.*?)```", section, re.S)[0]
    assert (EXAMPLES / "vendor_plant" / "acme-step.toml").read_text(encoding="utf-8") == block


def test_examples_are_linked_from_readme_and_importing() -> None:
    for doc in (ROOT / "README.md", ROOT / "docs" / "importing.md"):
        text = doc.read_text(encoding="utf-8")
        for script in ("fmpy_closed_loop.py", "compare_plants.py"):
            assert script in text, f"{doc.name} does not mention examples' {script}"
