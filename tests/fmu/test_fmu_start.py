"""Our FMUs in plain FMPy scripts: several in one process, cold start from the shipped kernels.

Every check runs in a fresh Python process with only fmpy imported by the script (as a user's
script would), an empty per-user cache (``MAGLEV_NUMBA_CACHE_DIR``) and no numba setting of
its own, so that whatever is compiled or loaded comes from the FMUs themselves
(:mod:`maglev_shaft._jit`, :mod:`orchestrator.fmu_build.jitcache`).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from trust_helpers import PLANT_SCRIPT, private_folder

from orchestrator.paper.bench import COLD_START_SCRIPT

#: run the FMUs named in argv[2:] (from folder argv[1]) one after another with simulate_fmu
_SEQUENCE = r"""
import json, sys
import fmpy
out = []
for name in sys.argv[2:]:
    res = fmpy.simulate_fmu(f"{sys.argv[1]}/{name}.fmu", stop_time=0.01, step_size=1e-3)
    out.append({"name": name, "rows": [list(map(float, r)) for r in res]})
jit = sys.modules["maglev_shaft._jit"]
print(json.dumps({"runs": out, "stats": jit.cache_stats()}))
"""



def _run(script: str, args: list[str], tmp_path: Path, **env_extra: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MAGLEV_"))}
    env["MAGLEV_NUMBA_CACHE_DIR"] = str(tmp_path / "user-cache")
    env.update(env_extra)
    return subprocess.run([sys.executable, "-c", script, *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)


def _json(proc: subprocess.CompletedProcess[str]) -> dict:
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("order", [
    ("ShaftPlantCurrent", "ShaftControllerCurrent", "ShaftPlantCurrent"),
    ("ShaftControllerCurrent", "ShaftPlantCurrent", "ShaftControllerCurrent"),
    ("ShaftPlantVoltage", "ShaftControllerVoltage", "ShaftControllerCurrent", "ShaftPlantCurrent"),
], ids=["plant-first", "controller-first", "voltage-then-current"])
def test_fmus_one_after_another_in_one_process(fmu_dir: Path, tmp_path: Path, order: tuple[str, ...]) -> None:
    """simulate_fmu of our FMUs one after another (each extracts and deletes its folder): every
    run succeeds, the process exits cleanly, each result equals that FMU's run on its own, and
    nothing is compiled (the FMUs' shipped kernels)."""
    res = _json(_run(_SEQUENCE, [str(fmu_dir), *order], tmp_path))
    assert [r["name"] for r in res["runs"]] == list(order)
    assert res["stats"]["compiled"] == 0 and res["stats"]["shipped_hits"] > 0, res["stats"]
    for name in dict.fromkeys(order):
        alone = _json(_run(_SEQUENCE, [str(fmu_dir), name], tmp_path))["runs"][0]["rows"]
        for run in res["runs"]:
            if run["name"] == name:
                assert len(run["rows"]) == 11 and run["rows"] == alone, name
    assert not (tmp_path / "user-cache").exists()


_ALIVE = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
folder = sys.argv[1]
def slave(name, unzipdir, inst):
    md = read_model_description(f"{folder}/{name}.fmu")
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=inst)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    return s, {v.name: v.valueReference for v in md.modelVariables}
dirs = {n: [extract(f"{folder}/{n}.fmu") for _ in range(2)]
        for n in ("ShaftPlantCurrent", "ShaftControllerCurrent", "ShaftPlantVoltage")}
alive = [slave("ShaftPlantCurrent", dirs["ShaftPlantCurrent"][0], "p1"),
         slave("ShaftControllerCurrent", dirs["ShaftControllerCurrent"][0], "c1"),
         slave("ShaftPlantCurrent", dirs["ShaftPlantCurrent"][1], "p2"),      # same FMU, other folder
         slave("ShaftPlantCurrent", dirs["ShaftPlantCurrent"][0], "p3"),      # same folder
         slave("ShaftPlantVoltage", dirs["ShaftPlantVoltage"][0], "v1")]
def run(pair, k0=0, n=5):
    for k in range(k0, k0 + n):
        for s, _ in pair:
            s.doStep(k * 1e-3, 1e-3)
    return [s.getReal([vr["Y"]])[0] if "Y" in vr else s.getReal([vr["Ta"]])[0] for s, vr in pair]
first = run(alive)
alive[0][0].terminate(); alive[0][0].freeInstance()
again = slave("ShaftPlantCurrent", dirs["ShaftPlantCurrent"][1], "p4")      # re-instantiate
second = run([again])                 # from t = 0 again: as p1 was
later = run([alive[2]], k0=5)         # p2 steps on after p1 was freed
for s, _ in [again] + alive[1:]:
    s.terminate(); s.freeInstance()
print(json.dumps({"first": first, "second": second, "later": later,
                  "stats": sys.modules["maglev_shaft._jit"].cache_stats()}))
"""


def test_instances_of_different_and_same_fmus_alive_at_once(fmu_dir: Path, tmp_path: Path) -> None:
    """Several FMU2Slave instances (different FMUs, the same FMU from two folders and from one)
    alive at once, one freed and another instantiated: all step, equal FMUs agree, clean exit."""
    res = _json(_run(_ALIVE, [str(fmu_dir)], tmp_path))
    p1, _c1, p2, p3, _v1 = res["first"]
    assert p1 == p2 == p3
    assert res["second"] == [p1] and p1 != 0.0
    assert res["later"][0] != p2
    assert res["stats"]["compiled"] == 0, res["stats"]


@pytest.mark.parametrize("mode", ["Current", "Voltage"])
def test_cold_start_loads_shipped_kernels(fmu_paths: dict[str, Path], tmp_path: Path, mode: str) -> None:
    """A fresh process (plain FMU2Slave: plant + controller, initialize, 10 steps of Ta) loads
    every kernel from the FMUs' shipped cache and compiles none; prints the measured times (the
    target is checked by ``orchestrate bench``, not here)."""
    res = _json(_run(COLD_START_SCRIPT, [str(fmu_paths[f"ShaftPlant{mode}"]), str(fmu_paths[f"ShaftController{mode}"])],
                     tmp_path))
    print(f"\ncold start {mode}: " + ", ".join(f"{k} {v:.3f}" for k, v in res.items() if k.endswith("_s")))
    assert res["connections"] > 0
    assert res["after_instantiate"]["compiled"] == 0
    assert res["kernels"]["compiled"] == 0 and res["kernels"]["shipped_hits"] >= 2, res["kernels"]
    assert res["cpu_name"] == "generic"
    assert not (tmp_path / "user-cache").exists()        # nothing written per user either


_PLANT = PLANT_SCRIPT


def _numba_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc"))


@pytest.mark.slow
def test_per_user_fallback_when_the_shipped_cache_does_not_fit(fmu_paths: dict[str, Path],
                                                               tmp_path: Path) -> None:
    """Another CPU setting: the shipped code does not fit, the kernels are compiled once into
    the per-user cache (never into the extraction folder) and loaded from there next time; an
    unwritable per-user folder gives one warning and a working FMU."""
    from fmpy import extract

    fmu = fmu_paths["ShaftPlantCurrent"]
    unzipdir = Path(extract(str(fmu), unzipdir=str(tmp_path / "x")))
    shipped = _numba_files(unzipdir)
    assert shipped, "the FMU ships no compiled kernels"
    reference = _json(_run(_PLANT, [str(fmu), str(unzipdir)], tmp_path))
    assert reference["stats"]["compiled"] == 0

    with private_folder() as private:   # one below /tmp, writable by all, is never used
        _fallback_checks(fmu, unzipdir, tmp_path, private, shipped, reference)


def _fallback_checks(fmu: Path, unzipdir: Path, tmp_path: Path, private: Path, shipped: list[Path],
                     reference: dict) -> None:
    other_cpu = {"NUMBA_CPU_NAME": "x86-64", "MAGLEV_NUMBA_CACHE_DIR": str(private / "user-cache")}
    first = _json(_run(_PLANT, [str(fmu), str(unzipdir)], tmp_path, **other_cpu))
    assert first["stats"]["compiled"] > 0 and first["stats"]["shipped_hits"] == 0, first["stats"]
    assert first["Y"] == reference["Y"]
    user = _numba_files(private / "user-cache")
    # compiled into folders named after the modules of the functions called from Python
    assert user and all(p.parts[-2].startswith(("maglev_shaft.", "maglev_plant.")) for p in user)
    assert any(p.parts[-2] == "maglev_plant.integrator" for p in user)
    assert _numba_files(unzipdir) == shipped                          # extraction folder untouched
    second = _json(_run(_PLANT, [str(fmu), str(unzipdir)], tmp_path, **other_cpu))
    assert second["stats"]["compiled"] == 0 and second["stats"]["user_hits"] > 0, second["stats"]

    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    unwritable = dict(other_cpu, MAGLEV_NUMBA_CACHE_DIR=str(blocker / "cache"))
    proc = _run(_PLANT, [str(fmu), str(unzipdir)], tmp_path, **unwritable)
    res = _json(proc)
    assert res["stats"]["compiled"] > 0 and res["stats"]["not_saved"] == res["stats"]["compiled"]
    assert res["Y"] == reference["Y"]
    assert proc.stderr.count("compiled kernels are not cached") == 1, proc.stderr[-2000:]
    assert _numba_files(unzipdir) == shipped


def test_plain_python_kernels_in_the_fmu(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """``MAGLEV_JIT=0``: the FMU runs its kernels as plain Python, no numba cache is touched."""
    from fmpy import extract

    fmu = fmu_paths["ShaftPlantCurrent"]
    unzipdir = extract(str(fmu), unzipdir=str(tmp_path / "x"))
    compiled = _json(_run(_PLANT, [str(fmu), str(unzipdir)], tmp_path))
    plain = _json(_run(_PLANT, [str(fmu), str(unzipdir)], tmp_path, MAGLEV_JIT="0"))
    assert plain["stats"] == {"shipped_hits": 0, "user_hits": 0, "compiled": 0, "not_saved": 0}
    assert plain["Y"] == pytest.approx(compiled["Y"], rel=1e-9, abs=1e-15)


@pytest.mark.slow
def test_shipped_kernel_cache_is_deterministic(fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    """A fresh compilation (other folders, other process) gives byte for byte the cache the
    FMUs ship: the build stays reproducible with the compiled kernels inside."""
    import tempfile

    from maglev_shaft._jit import CACHE_FOLDER, user_cache_root
    from orchestrator.fmu_build.build import FMU_SPECS, _package_dir, build_fmu
    from orchestrator.fmu_build.jitcache import generate

    for spec in FMU_SPECS:
        build_fmu(spec, tmp_path / "fmu", kernel_cache=None)
    with pytest.raises(RuntimeError, match="writable by others"):   # below /tmp: numba would save nothing
        generate(tmp_path / "fmu", tmp_path / "cache")
    # a private folder, as the build uses (below the per-user cache root)
    private = user_cache_root() / "build"
    private.mkdir(parents=True, exist_ok=True, mode=0o700)
    with tempfile.TemporaryDirectory(prefix="determinism.", dir=private) as tmp:
        cache = Path(tmp) / "cache"
        stats = generate(tmp_path / "fmu", cache)
        assert stats["compiled"] > 0 and stats["shipped_hits"] == 0
        fresh = {p.relative_to(cache).as_posix(): p.read_bytes()
                 for p in cache.rglob("*") if p.is_file() and len(p.relative_to(cache).parts) == 3}
    import zipfile

    shipped: dict[str, bytes] = {}
    for fmu in fmu_paths.values():
        with zipfile.ZipFile(fmu) as z:
            for n in z.namelist():
                if n.startswith(f"resources/{CACHE_FOLDER}/"):
                    shipped[n.split("/", 2)[2]] = z.read(n)
    assert shipped and set(shipped) == set(fresh)
    assert all(shipped[n] == fresh[n] for n in shipped), [n for n in shipped if shipped[n] != fresh[n]]
    assert _package_dir("maglev_shaft")      # the sources the FMUs bundle are this checkout's


def test_bench_cold_start_takes_fmu_paths_relative_to_the_current_folder(
        fmu_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``orchestrate bench --fmu-dir build/fmu``: the fresh processes of the cold start run in
    temporary folders, so the paths are made absolute first (they were passed on as given, and
    the first process could not find the FMU)."""
    from orchestrator.paper.bench import cold_start_once

    monkeypatch.chdir(fmu_dir.parent)
    rel = Path(fmu_dir.name)
    res = cold_start_once(rel / "ShaftPlantCurrent.fmu", rel / "ShaftControllerCurrent.fmu")
    assert res["total_s"] > 0.0 and res["process_s"] >= res["total_s"]
