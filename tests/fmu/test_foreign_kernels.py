"""No compiled kernel or pickle from outside the FMU runs: plain FMPy hosts, ``orchestrate run``,
``orchestrate check`` and ``orchestrate build``.

Every planted file is a numba cache index named like one the FMUs ship, whose unpickling
creates a marker file; the marker must never appear.  Planted where :mod:`maglev_shaft._jit`
used to look: a ``sys.path`` entry's ``maglev_numba_cache/``, the host script's folder, the
per-user cache ``~/.cache/maglev-shaft-fmi/numba`` of a temporary ``HOME`` (world-writable).
``NUMBA_CPU_NAME=host`` makes the shipped code not fit, so the FMU falls back to the per-user
cache (and compiles in memory).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from trust_helpers import PLANT_SCRIPT, last_json, planted_bytes, private_folder

from maglev_shaft._jit import CACHE_FOLDER, JIT_ENABLED, file_sha256
from orchestrator.fmu_build.kernel_pickles import foreign_globals

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason="numba is not installed")

def _shipped_indexes(fmus: list[Path]) -> list[str]:
    """``<key>/<module>/<file>.nbi`` of every index the FMUs ship."""
    out: set[str] = set()
    for fmu in fmus:
        with zipfile.ZipFile(fmu) as z:
            prefix = f"resources/{CACHE_FOLDER}/"
            out.update(n[len(prefix):] for n in z.namelist() if n.startswith(prefix) and n.endswith(".nbi"))
    return sorted(out)


def _plant_everywhere(tmp_path: Path, indexes: list[str], marker: Path) -> dict[str, str]:
    """Planted indexes in every old place; returns the environment that points there."""
    home = tmp_path / "home"
    entry = tmp_path / "entry"
    roots = [entry / CACHE_FOLDER, tmp_path / "cwd" / CACHE_FOLDER, home / ".cache" / "maglev-shaft-fmi" / "numba"]
    data = planted_bytes(marker)
    for root in roots:
        for rel in indexes:
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(data)
    for p in [home, *home.rglob("*")]:
        if p.is_dir():
            p.chmod(0o777)                                  # the world-writable per-user cache
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MAGLEV_"))}
    env.pop("XDG_CACHE_HOME", None)
    env.update(HOME=str(home), PYTHONPATH=str(entry))
    return env


@pytest.mark.parametrize("cpu", ["generic", "host"])
def test_plain_fmpy_host_runs_no_planted_index(fmu_paths: dict[str, Path], tmp_path: Path, cpu: str) -> None:
    """A user's FMPy script next to planted indexes (its folder, a ``PYTHONPATH`` entry, a 0777
    per-user cache): the FMU loads its own kernels (``generic``) or compiles in memory
    (``host``: the shipped code does not fit), and the marker stays absent."""
    from fmpy import extract

    fmu = fmu_paths["ShaftPlantCurrent"]
    marker = tmp_path / "ran.txt"
    env = _plant_everywhere(tmp_path, _shipped_indexes(list(fmu_paths.values())), marker)
    clean = {k: v for k, v in env.items() if k not in ("HOME", "PYTHONPATH")}
    (tmp_path / "clean").mkdir()
    unzipdir = extract(str(fmu), unzipdir=str(tmp_path / "x"))
    reference = last_json(subprocess.run([sys.executable, "-c", PLANT_SCRIPT, str(fmu), unzipdir],
                                         cwd=tmp_path / "clean", env=clean, capture_output=True, text=True,
                                         timeout=900))
    proc = subprocess.run([sys.executable, "-c", PLANT_SCRIPT, str(fmu), unzipdir], cwd=tmp_path / "cwd",
                          env=dict(env, NUMBA_CPU_NAME=cpu), capture_output=True, text=True, timeout=900)
    res = last_json(proc)
    assert not marker.exists()
    assert res["Y"] == reference["Y"]
    if cpu == "host":
        assert res["stats"]["compiled"] > 0 and res["stats"]["user_hits"] == 0
        assert proc.stderr.count("compiled kernels are not cached") == 1, proc.stderr[-2000:]
    else:
        assert res["stats"]["compiled"] == 0 and res["stats"]["shipped_hits"] > 0


def test_orchestrate_run_runs_no_planted_index(fmu_dir: Path, fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """``orchestrate run`` (master and FMUs in one process) with the same planted indexes."""
    marker = tmp_path / "ran.txt"
    env = _plant_everywhere(tmp_path, _shipped_indexes(list(fmu_paths.values())), marker)
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "fig2-mean", "--set",
                           "scenario.stop_time=0.02", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out")],
                          cwd=tmp_path / "cwd", env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not marker.exists()


def _with_entry(src: Path, dest: Path, name: str, data: bytes) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info, data if info.filename == name else zin.read(info))
    return dest


def test_orchestrate_check_reports_a_foreign_pickle(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """An FMU whose shipped index names a foreign global: ``orchestrate check`` names the file
    and the global and fails; the shipped FMUs pass this scan."""
    from orchestrator.fmu_build.kernel_pickles import scan_archive

    for fmu in fmu_paths.values():
        assert scan_archive(fmu) == {}, fmu.name
    src = fmu_paths["ShaftPlantCurrent"]
    index = f"resources/{CACHE_FOLDER}/" + _shipped_indexes([src])[0]
    marker = tmp_path / "ran.txt"
    bad = _with_entry(src, tmp_path / "ShaftPlantCurrent.fmu", index, planted_bytes(marker))
    proc = subprocess.run([sys.executable, "-c", "import sys; from orchestrator.cli import main; "
                           "sys.exit(main(['check', sys.argv[1]]))", str(bad)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 1
    assert index in proc.stdout and "io.open" in proc.stdout, proc.stdout
    assert not marker.exists()


@pytest.mark.slow
def test_two_builds_with_a_tampered_cache_between_are_byte_identical(fmu_dir: Path, tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The build's kept kernel cache tampered with between two builds (a shipped index replaced
    by a planted pickle and its recorded digest rewritten to match, a planted file added): the
    second build refuses the cache, compiles it again and writes the same bytes as the first;
    the planted code never runs.  Private cache root (below the home folder)."""
    from orchestrator.fmu_build.build import FMU_SPECS, _package_dir, build_fmus
    from orchestrator.fmu_build.jitcache import RECORD, _sources_key, verify

    with private_folder("maglev-build-test-") as private:
        from maglev_shaft._jit import user_cache_root

        key = _sources_key([_package_dir(p) for p in sorted({p for s in FMU_SPECS for p in s.bundled})])
        kept = user_cache_root() / "build" / key            # what the fmu_dir fixture's build kept
        assert verify(kept) is None
        shutil.copytree(kept, private / "build" / key)
        monkeypatch.setenv("MAGLEV_NUMBA_CACHE_DIR", str(private))
        first = {p.name: p.read_bytes() for p in build_fmus(tmp_path / "a")}
        assert first == {p.name: p.read_bytes() for p in sorted(fmu_dir.glob("*.fmu"))}

        final = private / "build" / key
        record = json.loads((final / RECORD).read_text())
        marker = tmp_path / "ran.txt"
        planted = planted_bytes(marker)
        victim = next(rel for rel in sorted(record["sha256"]) if rel.endswith(".nbi"))
        (final / "cache" / victim).write_bytes(planted)
        record["sha256"][victim] = file_sha256(planted)
        (final / RECORD).write_text(json.dumps(record))
        assert "io.open" in (verify(final) or "")
        assert foreign_globals(planted) == ["io.open"]

        second = {p.name: p.read_bytes() for p in build_fmus(tmp_path / "b")}
        assert not marker.exists()
        assert second == first
        assert verify(final) is None                          # compiled again, as recorded
        (final / "cache" / "extra.nbi").write_bytes(planted)
        assert "not listed" in (verify(final) or "")
