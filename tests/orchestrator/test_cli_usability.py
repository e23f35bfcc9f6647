"""Smaller usability items of the CLI: the default FMU folder, progress
output in logs, log lines and progress bars, ``-v`` without matplotlib's debug lines, the
result summary of ``orchestrate run``."""
from __future__ import annotations

import io
import logging
from pathlib import Path

import pytest

from orchestrator import cli
from orchestrator.fmu_build import build
from orchestrator.progress import ProgressBar, TqdmLoggingHandler
from orchestrator.provenance import project_version


def test_default_fmu_dir_is_the_checkouts_whatever_the_current_directory(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    root = Path(build.__file__).resolve().parents[2]
    monkeypatch.chdir(tmp_path)
    assert build.default_build_dir() == root / "build" / "fmu"
    # an installed copy (no checkout around the package): the user cache, one set per version
    monkeypatch.setattr(build, "checkout_root", lambda: None)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert build.default_build_dir() == tmp_path / "cache" / "maglev-shaft-fmi" / "fmu" / project_version()
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert build.default_build_dir() == Path.home() / ".cache" / "maglev-shaft-fmi" / "fmu" / project_version()


def test_progress_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    bar = ProgressBar(50, "run", "sweepy", file=out, min_interval=0.0)
    for _ in range(50):
        bar.update()
    bar.set_postfix(failed=2)
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10                                     # every 10 %
    assert lines[0].startswith("sweepy: 5/50 runs (10 %) in ")
    assert lines[-1].startswith("sweepy: 50/50 runs (100 %) in ")
    # at most one line per min_interval, but always the last one; a stopped task says where
    out = io.StringIO()
    bar = ProgressBar(1000, "step", "fig2", file=out, min_interval=3600.0)
    for _ in range(400):
        bar.update()
    bar.close()
    assert out.getvalue().splitlines() == [out.getvalue().splitlines()[-1]]
    assert out.getvalue().startswith("fig2: 400/1000 steps (40 %)")
    silent = io.StringIO()
    bar = ProgressBar(10, "run", "x", file=silent, enabled=False)
    bar.update(10)
    bar.close()
    assert silent.getvalue() == ""


def test_log_lines_are_written_through_tqdm_write(monkeypatch: pytest.MonkeyPatch) -> None:
    from tqdm import tqdm

    written: list[str] = []
    monkeypatch.setattr(tqdm, "write", classmethod(lambda cls, s, file=None, **kw: written.append(s)))
    logger = logging.getLogger("test_cli_usability.tqdm")
    handler = TqdmLoggingHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    logger.addHandler(handler)
    logger.propagate = False
    try:
        logger.warning("above the bar")
    finally:
        logger.removeHandler(handler)
    assert written == ["WARNING above the bar"]


def test_verbose_cli_keeps_matplotlib_at_warning(capsys: pytest.CaptureFixture[str]) -> None:
    logging.getLogger("matplotlib").setLevel(logging.NOTSET)
    assert cli.main(["-v", "list"]) == 0
    assert logging.getLogger("matplotlib").getEffectiveLevel() == logging.WARNING
    assert logging.getLogger("PIL").getEffectiveLevel() == logging.WARNING


def test_run_ends_with_a_one_line_summary_and_prints_progress_in_logs(
        fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["run", "fig2-mean", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir),
                   "--set", "scenario.stop_time=0.02"])
    captured = capsys.readouterr()
    assert rc == 0
    last = captured.out.strip().splitlines()[-1]
    assert last.startswith("fig2-mean: ok; max abs(Y - Y_ref) ")
    assert "peak current" in last and "J over [0, 20) ms (mean " in last and "200 steps in" in last
    # stderr is not a terminal here: the run's progress is a line, not silence
    assert "fig2-mean: 200/200 steps (100 %) in " in captured.err


def test_list_shows_the_builtin_sweeps(capsys: pytest.CaptureFixture[str]) -> None:
    from orchestrator.sweep import builtin_sweeps

    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    at = out.index("sweeps (orchestrate sweep NAME):")
    listed = [line.split()[0] for line in out[at + 1:]]
    assert listed == list(builtin_sweeps()) and "ta-discretization" in listed
    assert any("Tracking error vs Ta" in line for line in out[at + 1:])
