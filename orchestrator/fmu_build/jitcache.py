"""The compiled kernels every FMU ships: numba's cache built at FMU build time.

``orchestrate build`` (:func:`orchestrator.fmu_build.build.build_fmus`) calls :func:`kernel_cache` once,
with a function that builds the FMUs without a cache into a folder (this module does not
build FMUs itself).  :func:`kernel_cache` has the FMUs built into a temporary folder and runs
:data:`EXERCISE_SCENARIOS` (current and voltage control, mean-value and quasi-continuous,
with and without the disturbance feedback, touchdown on the backup bearings, sensor
drop-outs, ...) through the master in a fresh Python process with ``NUMBA_CPU_NAME=generic``
(a portable x86-64 target: ``magic_tuple`` is ``(triple, 'generic', '')``) and
``PYTHONHASHSEED=0``, compiling every kernel signature the FMUs use into an empty per-user
cache root (:data:`maglev_shaft._jit.CACHE_DIR_ENV`).  Then each group of
:data:`EXERCISE_GROUPS` (the current pair, the voltage pair, the PID controller) runs again in
a process that loads everything from that cache; only the files loaded are kept (the kernels
called from Python, not their inlined callees).  :func:`entries_for` selects, per FMU, the
files its group loaded from the modules of the packages it bundles, as
``resources/maglev_numba_cache/<content key>/<module>/...`` (read at run time by
:mod:`maglev_shaft._jit`).

The files are byte-identical from run to run and from folder to folder because (a) the hash
seed is fixed (numba's type codes in the pickled signatures follow set iteration order), (b)
the type-annotation text, which holds memory addresses and the source path, is not cached
(:mod:`maglev_shaft._jit`), and (c) no kernel contains a numpy array expression (numba names
those functions after their memory address).  The result is kept below
``user_cache_root()/build/<key>`` (key: the sources of all bundled packages, this module,
the versions of Python, numba and llvmlite), so that building again compiles nothing.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable, Mapping, Sequence

__all__ = ["EXERCISE_GROUPS", "EXERCISE_SCENARIOS", "FMU_GROUPS", "RECORD", "entries_for", "generate",
           "kernel_cache", "verify"]

log = logging.getLogger(__name__)

#: the key of an exercise's overrides that runs it with ``MAGLEV_FMI_COMPILED=0`` (every step on the
#: FMUs' Python path, which calls the step kernels from Python: PythonFMU's binary, the switch)
PYTHON_PATH = "@python_path"
#: (built-in scenario, overrides) run at build time, per pair of FMUs; together they call every
#: kernel signature the FMUs of that pair call
EXERCISE_GROUPS: dict[str, tuple[tuple[str, Mapping[str, str]], ...]] = {
    "current": (("fig2-mean", {}), ("fig2-quasi", {}), ("fig2", {}), ("fig3-mean", {}),
                ("mismatch-nobeta", {}), ("mismatch", {}), ("drop", {}), ("plant-drop", {}),
                ("dropout", {}), ("noise", {}), ("unbalance", {}), ("impulse", {}),
                # the plant options (docs/design.md section 3.1): runout read from Python, the lags settled
                ("fig3-runout", {"scenario.stop_time": "0.002"}), ("fig2-all", {"scenario.stop_time": "0.002"}),
                # the step kernels called from Python, as without the native wrapper's compiled path
                ("fig2-mean", {"scenario.stop_time": "0.003", PYTHON_PATH: "1"})),
    "voltage": (("fig4", {}), ("fig4", {"controller.end_state": "1", "controller.flux_prediction": "1"}),
                ("fig4", {"controller.n_sub": "2"}), ("fig4", {"scenario.stop_time": "0.003", PYTHON_PATH: "1"})),
    "pid": (("fig2-pid", {}), ("fig3-pid", {})),
}
EXERCISE_SCENARIOS = tuple(sc for group in EXERCISE_GROUPS.values() for sc in group)
#: the exercise group whose loads an FMU ships (others: every file of its packages)
FMU_GROUPS = {"ShaftPlantCurrent": "current", "ShaftControllerCurrent": "current",
              "ShaftPlantVoltage": "voltage", "ShaftControllerVoltage": "voltage",
              "ShaftControllerPID": "pid"}

#: the record of a kept cache: ``{"stats": ..., "sha256": {path below cache/: hex digest}}``
RECORD = "complete.json"

_EXERCISE = r"""
import json, os, sys
from pathlib import Path
from orchestrator.master import Master
from orchestrator.scenario import load_scenario
fmu_dir = Path(sys.argv[1])
for name, over in json.loads(sys.argv[2]):
    over = dict(over)
    if over.pop("@python_path", None):
        os.environ["MAGLEV_FMI_COMPILED"] = "0"          # read at fmi2ExitInitializationMode
    else:
        os.environ.pop("MAGLEV_FMI_COMPILED", None)
    Master(load_scenario(name, fmu_dir, over), None).run()
from maglev_shaft._jit import cache_stats, loaded_cache_files
print(json.dumps({"stats": cache_stats(), "loaded": loaded_cache_files()}))
"""


def _sources_key(packages: Sequence[Path]) -> str:
    import llvmlite
    import numba

    h = hashlib.sha256()
    # numba's folder too: compiled code holds the source paths of numba's own functions that
    # can raise (their error messages), so caches made from two installations differ in bytes
    for v in (sys.version, numba.__version__, llvmlite.__version__, json.dumps(EXERCISE_SCENARIOS),
              str(Path(numba.__file__).resolve().parent)):
        h.update(v.encode())
    h.update(Path(__file__).read_bytes())
    for pkg in packages:
        for f in sorted(pkg.glob("*.py")):
            h.update(f"{pkg.name}/{f.name}".encode())
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:32]


def _exercise(fmu_dir: Path, cache_root: Path,
              scenarios: Sequence[tuple[str, Mapping[str, str]]] = EXERCISE_SCENARIOS) -> dict:
    env = dict(os.environ, NUMBA_CPU_NAME="generic", PYTHONHASHSEED="0", MAGLEV_JIT="1",
               MAGLEV_NUMBA_CACHE_DIR=str(cache_root))
    env.pop("NUMBA_CPU_FEATURES", None)
    with tempfile.TemporaryDirectory(prefix="maglev_jit_") as cwd:
        done = subprocess.run([sys.executable, "-c", _EXERCISE, str(fmu_dir),
                               json.dumps(scenarios)], cwd=cwd, env=env,
                              capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling the kernels failed: {done.stderr.strip()[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def generate(fmu_dir: Path, cache_root: Path,
             on_pass: Callable[[], object] | None = None) -> dict[str, int]:
    """Compile every kernel signature the FMUs in ``fmu_dir`` use into ``cache_root``.

    Runs :data:`EXERCISE_SCENARIOS` in a fresh process that compiles, then each group of
    :data:`EXERCISE_GROUPS` in another that loads everything from ``cache_root``; keeps only
    the files those runs loaded (kernels called from Python; their callees are compiled into
    them), so the FMUs carry no code they never load, and lists each group's files in
    ``loaded.json`` (:func:`entries_for`).  Returns the first run's ``compiled`` count and
    the files kept and dropped.

    Raises
    ------
    RuntimeError
        If ``cache_root`` is not a private folder (numba's cache is used only in one, see
        :func:`maglev_shaft._jit.unsafe_folder`: nothing would be saved), a process fails, or
        the second one still compiles (a signature that cannot be cached).
    """
    from maglev_shaft._jit import unsafe_folder

    cache_root.mkdir(parents=True, exist_ok=True, mode=0o700)
    why = unsafe_folder(str(cache_root))
    if why is not None:
        raise RuntimeError(f"cannot compile the kernels into {cache_root}: {why} (compiled kernels are "
                           "cached only in a private folder)")
    first = _exercise(fmu_dir, cache_root)["stats"]
    if on_pass is not None:       # progress: one of 1 + len(EXERCISE_GROUPS) passes done
        on_pass()
    loaded: dict[str, list[str]] = {}
    for group, scenarios in EXERCISE_GROUPS.items():
        again = _exercise(fmu_dir, cache_root, scenarios)
        if on_pass is not None:
            on_pass()
        if again["stats"]["compiled"]:
            raise RuntimeError(f"kernels compiled again from a complete cache: {again['stats']}")
        loaded[group] = again["loaded"]
    keep = {f for files in loaded.values() for f in files}
    dropped = 0
    for path in sorted(cache_root.rglob("*")):
        if path.is_file() and path.relative_to(cache_root).as_posix() not in keep:
            path.unlink()
            dropped += 1
    (cache_root / "loaded.json").write_text(json.dumps(loaded, indent=1, sort_keys=True) + "\n")
    return {"compiled": first["compiled"], "shipped_hits": first["shipped_hits"],
            "kept_files": len(keep), "dropped_files": dropped}


def kernel_cache(packages: Sequence[Path], build_uncached: Callable[[Path], object]) -> Path | None:
    """Folder of the generated cache (``<content key>/<module>/<numba files>``) for the sources
    of ``packages``; built on first use, then reused.

    Parameters
    ----------
    packages : sequence of Path
        The folders of every bundled package (their sources make the cache's key).
    build_uncached : callable
        ``build_uncached(folder)`` writes every FMU, without compiled kernels, into ``folder``
        (:func:`orchestrator.fmu_build.build.build_fmus` passes one); :func:`generate` runs them.

    Returns
    -------
    Path or None
        ``None`` (with a warning) where the kernels are not compiled (``MAGLEV_JIT=0``, no numba).
    """
    from maglev_shaft._jit import CACHE_DIR_ENV, JIT_ENABLED, file_sha256, unsafe_folder, user_cache_root

    if not JIT_ENABLED:
        log.warning("FMUs are built without compiled kernels (MAGLEV_JIT=0 or no numba): they "
                    "will compile at the target")
        return None
    key = _sources_key(packages)
    root = user_cache_root() / "build"
    for folder in reversed([root, *root.parents]):     # created private where missing
        if not folder.is_dir():
            folder.mkdir(mode=0o700)
    why = unsafe_folder(str(root))
    if why:
        raise RuntimeError(f"the kernels cannot be compiled for the FMUs: {why}; set {CACHE_DIR_ENV} "
                           "to a folder owned by you and writable by nobody else")
    final = root / key
    if (final / RECORD).is_file():
        problem = verify(final)
        if problem is None:
            return final / "cache"
        log.warning("the kernel cache in %s is not used (%s): compiling it again", final, problem)
        shutil.rmtree(final)
    with tempfile.TemporaryDirectory(prefix=f"{key}.", dir=root) as tmp:
        work = Path(tmp)
        fmus = work / "fmu"
        build_uncached(fmus)
        log.info("compiling the kernels for the FMUs' cache (NUMBA_CPU_NAME=generic; a few "
                 "minutes, once per change of the model's sources)")
        from ..progress import ProgressBar

        bar = ProgressBar(1 + len(EXERCISE_GROUPS), "pass", "compiling kernels", heartbeat=15.0)
        try:
            stats = generate(fmus, work / "cache", on_pass=lambda: bar.update(1))
        finally:
            bar.close()
        shutil.rmtree(fmus)
        digests = {p.relative_to(work / "cache").as_posix(): file_sha256(p.read_bytes())
                   for p in sorted((work / "cache").rglob("*")) if p.is_file()}
        (work / RECORD).write_text(json.dumps({"stats": stats, "sha256": digests}, indent=1,
                                              sort_keys=True) + "\n")
        try:
            os.replace(work, final)
        except OSError:       # another build finished first: same content
            pass
        work.mkdir(exist_ok=True)  # for TemporaryDirectory's cleanup
    problem = verify(final)
    if problem is not None:
        raise RuntimeError(f"the kernel cache in {final} is not as compiled: {problem}")
    return final / "cache"


def _record(final: Path) -> dict[str, str]:
    data = json.loads((final / RECORD).read_text())
    digests = data["sha256"]
    if not isinstance(digests, dict):
        raise ValueError(f"{RECORD} has no table of digests")
    return {str(k): str(v) for k, v in digests.items()}


def verify(final: Path) -> str | None:
    """Why the cache a build kept in ``final`` must not be shipped, or ``None``: the folder is
    private (:func:`maglev_shaft._jit.unsafe_folder`), every file below ``cache/`` is listed in
    :data:`RECORD` with the SHA-256 written when it was compiled and has it, and no pickle names
    a global outside numba's own (:func:`orchestrator.fmu_build.kernel_pickles.foreign_globals`)."""
    from maglev_shaft._jit import file_sha256, unsafe_folder

    from .kernel_pickles import scan_files

    why = unsafe_folder(str(final))
    if why:
        return why
    try:
        digests = _record(final)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return f"{RECORD} is not readable ({exc})"
    files: list[tuple[str, bytes]] = []
    cache = final / "cache"
    for path in sorted(cache.rglob("*")):
        rel = path.relative_to(cache).as_posix()
        if path.is_symlink() or (path.is_file() and rel not in digests):
            return f"{rel} is not listed in {RECORD}"
        if path.is_file():
            data = path.read_bytes()
            if file_sha256(data) != digests[rel]:
                return f"{rel} differs from its digest in {RECORD}"
            files.append((rel, data))
    missing = sorted(set(digests) - {rel for rel, _ in files})
    if missing:
        return f"{missing[0]} is missing"
    foreign = scan_files(files)
    if foreign:
        name, globals_ = next(iter(foreign.items()))
        return f"{name} names {', '.join(globals_)}, outside numba's own"
    return None


def entries_for(cache: Path | None, bundled: Sequence[str], model_name: str | None = None
                ) -> dict[str, bytes]:
    """``resources/maglev_numba_cache/...`` archive entries of the modules of the ``bundled``
    packages (empty without a cache); for a model of :data:`FMU_GROUPS`, only the files its
    group loaded (a current controller carries no voltage kernels)."""
    from maglev_shaft._jit import CACHE_FOLDER, file_sha256

    out: dict[str, bytes] = {}
    if cache is None:
        return out
    try:
        digests = _record(cache.parent)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RuntimeError(f"the kernel cache {cache} has no readable {RECORD} ({exc})") from None
    wanted: set[str] | None = None
    listing = cache / "loaded.json"
    if model_name in FMU_GROUPS and listing.is_file():
        wanted = set(json.loads(listing.read_bytes())[FMU_GROUPS[model_name]])
    for path in sorted(cache.rglob("*")):
        rel = path.relative_to(cache)
        if (path.is_file() and len(rel.parts) == 3 and rel.parts[1].split(".", 1)[0] in bundled
                and (wanted is None or rel.as_posix() in wanted)):
            data = path.read_bytes()
            if digests.get(rel.as_posix()) != file_sha256(data):     # changed since verify()
                raise RuntimeError(f"{path} differs from its digest in {RECORD}: not shipped")
            out[f"resources/{CACHE_FOLDER}/{rel.as_posix()}"] = data
    return out
