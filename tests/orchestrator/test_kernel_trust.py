"""Compiled kernels come only from the FMU and from a private, recorded per-user cache.

A numba cache index is a pickle that numba unpickles before anything else, so a planted one
runs its code.  Each planted file here is a pickle whose unpickling creates a marker file
(``open(marker, "w")``, pickled as ``io.open``); the tests assert that the marker never appears, wherever
the file was planted (a ``sys.path`` entry's ``maglev_numba_cache/``, the current folder, a
world-writable per-user cache, a private one whose manifest does not list the file), and that
the kernel still gives its result (compiled in memory).  Fresh processes, kernels of the
checkout (no FMUs needed); the FMU hosts are in ``tests/fmu/test_foreign_kernels.py``.
"""
from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from trust_helpers import Planted, last_json, planted_bytes, private_folder

from maglev_shaft._jit import JIT_ENABLED, MANIFEST, file_sha256, unsafe_folder
from orchestrator.fmu_build.kernel_pickles import foreign_globals, pickle_globals, scan_archive

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason="numba is not installed")


@pytest.fixture
def private_dir() -> Iterator[Path]:
    with private_folder("maglev-trust-test-") as folder:
        yield folder


#: a fresh process: where the kernel's cache files would be, or the kernel's value and stats
_KERNEL = r"""
import json, sys
from maglev_shaft import geometry
from maglev_shaft._jit import cache_stats
k = geometry.bearing_displacements
if sys.argv[1] == "where":
    cf = k._cache._cache_file
    print(json.dumps({"subpath": cf._locator.subpath, "index": cf._index_name}))
else:
    print(json.dumps({"value": list(k(1e-4, 2e-4, 3e-4, 1e-3, 2e-3, 0.1, 0.2)), "stats": cache_stats()}))
"""


def _run(args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MAGLEV_"))}
    base.update(env)
    return subprocess.run([sys.executable, "-c", _KERNEL, *args], cwd=cwd, env=base,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def kernel_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    return last_json(_run(["where"], tmp_path_factory.mktemp("where")))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> list[float]:
    tmp = tmp_path_factory.mktemp("ref")
    return last_json(_run(["value"], tmp, MAGLEV_JIT="0"))["value"]


def _plant(root: Path, files: dict[str, str], marker: Path, mode: int | None = None) -> Path:
    folder = root / files["subpath"]
    folder.mkdir(parents=True, exist_ok=True)
    (folder / files["index"]).write_bytes(planted_bytes(marker))
    if mode is not None:
        for p in [root, *sorted(root.rglob("*"))]:
            if p.is_dir():
                p.chmod(mode)
    return folder


def test_planted_index_on_sys_path_and_in_the_current_folder_is_not_loaded(
        tmp_path: Path, private_dir: Path, kernel_files: dict[str, str], reference: list[float]) -> None:
    """``<sys.path entry>/maglev_numba_cache/`` and ``./maglev_numba_cache/`` (searched before):
    never read; the kernel compiles into the (empty, private) per-user cache."""
    marker = tmp_path / "ran.txt"
    entry = tmp_path / "entry"
    _plant(entry / "maglev_numba_cache", kernel_files, marker)
    _plant(tmp_path / "maglev_numba_cache", kernel_files, marker)
    res = last_json(_run(["value"], tmp_path, PYTHONPATH=str(entry), MAGLEV_NUMBA_CACHE_DIR=str(private_dir / "c")))
    assert not marker.exists()
    assert res["value"] == pytest.approx(reference, rel=1e-12)
    assert res["stats"]["compiled"] >= 1 and res["stats"]["shipped_hits"] == 0


@pytest.mark.parametrize("where", ["xdg", "home", "explicit"])
def test_planted_index_in_a_world_writable_user_cache_is_not_loaded(
        tmp_path: Path, kernel_files: dict[str, str], reference: list[float], where: str) -> None:
    """The per-user cache ``~/.cache/maglev-shaft-fmi/numba`` (via ``HOME``, ``XDG_CACHE_HOME``
    or ``MAGLEV_NUMBA_CACHE_DIR``) in a 0777 folder: not read, not written, one warning."""
    marker = tmp_path / "ran.txt"
    home = tmp_path / "home"
    env = {"HOME": str(home)}
    if where == "xdg":
        env["XDG_CACHE_HOME"] = str(home / "xdg")
        root = home / "xdg" / "maglev-shaft-fmi" / "numba"
    elif where == "home":
        root = home / ".cache" / "maglev-shaft-fmi" / "numba"
    else:
        root = home / "explicit"
        env["MAGLEV_NUMBA_CACHE_DIR"] = str(root)
    folder = _plant(root, kernel_files, marker, mode=0o777)
    proc = _run(["value"], tmp_path, **env)
    res = last_json(proc)
    assert not marker.exists()
    assert res["value"] == pytest.approx(reference, rel=1e-12)
    assert res["stats"]["user_hits"] == 0 and res["stats"]["not_saved"] == res["stats"]["compiled"] >= 1
    assert proc.stderr.count("compiled kernels are not cached") == 1, proc.stderr[-2000:]
    assert "writable by others" in proc.stderr
    assert sorted(p.name for p in folder.iterdir()) == [kernel_files["index"]]     # nothing written


def test_private_user_cache_is_recorded_and_reused(private_dir: Path, tmp_path: Path,
                                                   reference: list[float]) -> None:
    """The kernel compiles once into a private per-user cache whose manifest lists every file
    with its SHA-256; the next process loads it from there."""
    cache = private_dir / "c"
    first = last_json(_run(["value"], tmp_path, MAGLEV_NUMBA_CACHE_DIR=str(cache)))
    assert first["stats"]["compiled"] >= 1 and first["stats"]["not_saved"] == 0
    manifests = sorted(cache.rglob(MANIFEST))
    assert manifests
    for m in manifests:
        listed = json.loads(m.read_text())["sha256"]
        files = {p.name: file_sha256(p.read_bytes()) for p in m.parent.iterdir()
                 if p.suffix in (".nbi", ".nbc")}
        assert files and listed == files
    second = last_json(_run(["value"], tmp_path, MAGLEV_NUMBA_CACHE_DIR=str(cache)))
    assert second["stats"]["compiled"] == 0 and second["stats"]["user_hits"] >= 1, second["stats"]
    assert second["value"] == first["value"] == pytest.approx(reference, rel=1e-12)


@pytest.mark.parametrize("tamper", ["unlisted-file", "replaced-index", "broken-manifest"])
def test_private_user_cache_not_as_recorded_is_not_loaded(private_dir: Path, tmp_path: Path,
                                                          kernel_files: dict[str, str],
                                                          reference: list[float], tamper: str) -> None:
    """A private per-user cache with a file its manifest does not list, an index that differs
    from its recorded digest, or an unreadable manifest: nothing in the folder is unpickled."""
    cache = private_dir / "c"
    last_json(_run(["value"], tmp_path, MAGLEV_NUMBA_CACHE_DIR=str(cache)))      # a recorded cache
    folder = cache / kernel_files["subpath"]
    marker = tmp_path / "ran.txt"
    if tamper == "unlisted-file":
        (folder / "other-1.py311.nbi").write_bytes(planted_bytes(marker))
    elif tamper == "replaced-index":
        (folder / kernel_files["index"]).write_bytes(planted_bytes(marker))
    else:
        (folder / MANIFEST).write_text("{not json")
        (folder / kernel_files["index"]).write_bytes(planted_bytes(marker))
    proc = _run(["value"], tmp_path, MAGLEV_NUMBA_CACHE_DIR=str(cache))
    res = last_json(proc)
    assert not marker.exists()
    assert res["stats"]["user_hits"] == 0 and res["stats"]["compiled"] >= 1
    assert res["value"] == pytest.approx(reference, rel=1e-12)
    assert proc.stderr.count("compiled kernels are not cached") == 1, proc.stderr[-2000:]


def test_unsafe_folder_rule(tmp_path: Path, private_dir: Path) -> None:
    """Private: owned by the user or root, writable by nobody else, all the way up."""
    assert unsafe_folder(str(private_dir)) is None
    assert "writable by others" in (unsafe_folder(str(tmp_path)) or "")     # below /tmp (1777)
    sub = private_dir / "a" / "b"
    sub.mkdir(parents=True)
    (private_dir / "a").chmod(0o775)
    assert "writable by others" in (unsafe_folder(str(sub)) or "")
    (private_dir / "a").chmod(0o755)
    assert unsafe_folder(str(sub)) is None
    link = private_dir / "link"
    link.symlink_to(tmp_path)                      # a private path to an open folder
    assert unsafe_folder(str(link)) is not None
    assert "cannot be checked" in (unsafe_folder(str(private_dir / "missing")) or "")


def test_pickle_globals_without_unpickling(tmp_path: Path) -> None:
    """The scanner lists what a pickle would import, runs nothing, and tells numba's own from
    foreign globals."""
    marker = tmp_path / "ran.txt"
    data = pickle.dumps("0.68.1") + planted_bytes(marker)      # index layout: version, then payload
    assert pickle_globals(data) == ["io.open"]
    assert foreign_globals(data) == ["io.open"]
    assert foreign_globals(pickle.dumps(Planted(marker), protocol=0)) == ["io.open"]
    assert not marker.exists()
    import numpy as np

    own = pickle.dumps((np.dtype("float64"), (1, 2.0), {"a": [1]}))
    assert pickle_globals(own) == ["numpy.dtype"] and foreign_globals(own) == []
    assert foreign_globals(b"not a pickle")[0].startswith("<not a pickle")


def test_scan_archive_reports_a_foreign_pickle(tmp_path: Path) -> None:
    """An FMU archive whose shipped ``.nbi`` names ``io.open``: reported with its name."""
    import zipfile

    marker = tmp_path / "ran.txt"
    fmu = tmp_path / "x.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("resources/maglev_numba_cache/k/maglev_shaft.geometry/f-1.py311.nbi", planted_bytes(marker))
        z.writestr("resources/maglev_numba_cache/k/maglev_shaft.geometry/f-1.py311.1.nbc", pickle.dumps((1, 2)))
    found = scan_archive(fmu)
    assert found == {"resources/maglev_numba_cache/k/maglev_shaft.geometry/f-1.py311.nbi": ["io.open"]}
    assert not marker.exists()
