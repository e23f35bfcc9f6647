"""``orchestrate bench``: what the FMUs and the master cost, measured in one run on this machine.

A benchmark, not a test: it reports numbers, it asserts nothing.  The first WARMUP samples of
every timed series are left out (they load the compiled kernels).  Measured:

* controller ``doStep`` at a sample (through FMI, every step a sample) and the pure compute
  time of :meth:`DiscreteFlatnessController.step` (median, p99, max over >= 2000 samples),
  for ``n_sub = 1`` and ``11``, current (``Ta = 1 ms``) and voltage (``Ta = 0.5 ms``) control;
* plant ``doStep`` per 1 ms of simulated time (through FMI) and the plant's position error
  against an adaptive DOP853 reference at ``rtol = 1e-12`` (Fig. 2-like closed loop);
* closed loops ``fig2-mean`` (communication step ``Ta``) and ``fig4`` through the master:
  wall time per simulated second, real-time factor, share of each FMU's ``doStep`` and of
  the master (FMI calls, recording);
* the same closed loops in process without FMI (simulator and controller objects), and the
  ratio of the two;
* cold start (:func:`cold_start`): a fresh process with plain FMPy (``FMU2Slave``) imports
  fmpy, extracts, instantiates and initializes plant + controller and takes their first 10
  steps of ``Ta`` (current and voltage pairs), with an empty per-user kernel cache, so the
  compiled kernels come from the FMUs; the same through the C host ``tests/c_host/fmu_host.c``
  where a C compiler is available (total wall time of the host process only).
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ["README_BEGIN", "README_END", "format_readme", "format_table", "run_benchmarks", "update_readme"]

_clock = time.perf_counter

#: samples left out at the start of every timed series: the first calls load the compiled
#: kernels (numba's cache, or a compilation) and are not the steady cost
WARMUP = 20


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s[WARMUP:] if len(samples_s) > 2 * WARMUP else samples_s) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "max_us": float(a.max()), "n": int(a.size)}


def _scenario_parts(name: str, fmu_dir: Path, overrides: Mapping[str, str]) -> tuple[Any, dict, dict]:
    from ..scenario import load_scenario

    sc = load_scenario(name, fmu_dir, dict(overrides))
    plant = dict(sc.instance("plant").parameters)
    ctl = dict(sc.instance("controller").parameters)
    return sc, plant, ctl


def in_process_loop(plant_values: Mapping[str, Any], ctl_values: Mapping[str, Any], mode: str,
                    stop_time: float, step_timer: Callable[[float], None] | None = None
                    ) -> tuple[float, np.ndarray]:
    """Closed loop without FMI at communication step ``Ta`` (timing of docs/design.md section 7).

    Returns the wall time [s] and the plant positions ``Y`` at the samples.
    """
    from maglev_control import Measurement
    from maglev_control.builder import build_controller
    from maglev_plant import PlantInputs
    from maglev_plant.builder import build_plant

    sim, sensors = build_plant(plant_values, mode)
    ctl = build_controller(ctl_values, mode)
    Ta = ctl.settings.Ta
    K = int(round(stop_time / Ta))
    model = sim.model
    t0 = _clock()
    out = ctl.initialize(0.0)
    U, D = out.coil, out.D_phi
    inputs = PlantInputs()
    Y = np.empty(K)
    for k in range(K):
        q = sim.q
        raw = np.concatenate(([q[0]], model.sensor_outputs(q)))
        y = sensors.measure(raw)
        currents = sim.measured_currents() if mode == "voltage" else None
        ts = _clock()
        nxt = ctl.step(k * Ta, Measurement(*y.tolist(), omega=float(sim.v[5]), phi=float(q[5]),
                                           currents=currents))
        if step_timer is not None:
            step_timer(_clock() - ts)
        inputs.coil, inputs.D_phi = U, D
        sim.step(Ta, inputs)
        Y[k] = sim.q[1]
        U, D = nxt.coil, nxt.D_phi
    return _clock() - t0, Y


def _controller_bench(fmu_dir: Path, name: str, mode: str, n_sub: int, samples: int) -> dict[str, Any]:
    """Pure compute (in process) and FMU doStep time of the controller at a sample."""
    from ..master import Master

    sc, plant, ctl = _scenario_parts(name, fmu_dir, {"controller.n_sub": str(n_sub)})
    Ta = float(ctl.get("Ta", 1e-3))
    stop = (samples + WARMUP) * Ta
    compute: list[float] = []
    in_process_loop(plant, ctl, mode, stop, compute.append)
    # through FMI: the master with step Ta, so every controller doStep is a sample
    from ..scenario import load_scenario

    sc = load_scenario(name, fmu_dir, {"controller.n_sub": str(n_sub), "scenario.step_size": repr(Ta),
                                       "scenario.stop_time": repr(stop)})
    master = Master(sc, None, timing=True, step_samples=True)
    master.run()
    assert master.step_samples is not None              # asked for by step_samples=True
    # the steps between samples (step Ta/10): the FMU's scaffolding and the reference (9) alone,
    # a bound of what the FMI layer adds to a sample's doStep
    n = 10
    sc = load_scenario(name, fmu_dir, {"controller.n_sub": str(n_sub), "scenario.step_size": repr(Ta / n),
                                       "scenario.stop_time": repr(stop)})
    between = Master(sc, None, timing=True, step_samples=True)
    between.run()
    assert between.step_samples is not None
    off_sample = [dt for k, dt in enumerate(between.step_samples["controller"]) if k % n]
    return {"scenario": name, "Ta_s": Ta, "n_sub": n_sub, "compute": _stats(compute),
            "fmu_doStep": _stats(master.step_samples["controller"]),
            "fmu_doStep_between_samples": _stats(off_sample)}


def _plant_bench(fmu_dir: Path, samples: int) -> dict[str, Any]:
    """Plant doStep per 1 ms (through FMI) and position error against a DOP853 reference."""
    from scipy.integrate import solve_ivp

    from maglev_control import Measurement
    from maglev_control.builder import build_controller
    from maglev_plant import PlantInputs
    from maglev_plant.builder import build_plant

    from ..master import Master
    from ..scenario import load_scenario

    sc = load_scenario("fig2-mean", fmu_dir, {"scenario.step_size": "0.001",
                                              "scenario.stop_time": repr((samples + WARMUP) * 1e-3)})
    master = Master(sc, None, timing=True, step_samples=True)
    master.run()
    # accuracy: the fig2-mean loop with our integrator vs. one with a tight adaptive reference
    _, plant, ctl_values = _scenario_parts("fig2-mean", fmu_dir, {})
    paths = []
    for reference in (False, True):
        sim, _ = build_plant(plant, "current")
        ctl = build_controller(ctl_values, "current")
        out = ctl.initialize(0.0)
        U, D = out.coil, out.D_phi
        pos = []
        for k in range(100):
            q = sim.q
            s = sim.model.sensor_outputs(q)
            nxt = ctl.step(k * 1e-3, Measurement(float(q[0]), *s.tolist(), omega=float(sim.v[5]), phi=float(q[5])))
            inp = PlantInputs(coil=U, D_phi=D)
            if reference:
                sol = solve_ivp(lambda t, x, sim=sim, inp=inp: sim.rhs(x, inp)[0], (0.0, 1e-3), sim.x, method="DOP853",
                                rtol=1e-12, atol=1e-15)
                sim.x = sol.y[:, -1].copy()
            else:
                sim.step(1e-3, inp)
            pos.append(np.concatenate(([sim.q[0]], sim.model.sensor_outputs(sim.q))))
            U, D = nxt.coil, nxt.D_phi
        paths.append(np.array(pos))
    err = float(np.abs(paths[0] - paths[1]).max())
    assert master.step_samples is not None              # asked for by step_samples=True
    return {"per_1ms_of_simulated_time": _stats(master.step_samples["plant"]),
            "position_error_vs_reference_m": err, "reference": "DOP853 rtol=1e-12 atol=1e-15, fig2-mean, 100 ms"}


def _loop_bench(fmu_dir: Path, name: str, mode: str, stop: float | None, repeats: int,
                native: bool = True) -> dict[str, Any]:
    from ..master import Master
    from ..scenario import load_scenario

    sc0, plant, ctl = _scenario_parts(name, fmu_dir, {})
    Ta = float(ctl.get("Ta", 1e-3))
    over = {"scenario.step_size": repr(Ta)}
    if stop is not None:
        over["scenario.stop_time"] = repr(stop)
    sc = load_scenario(name, fmu_dir, over)
    best: dict[str, Any] | None = None
    for _ in range(repeats):
        master = Master(sc, None, timing=True, native=native)
        master.run()
        tm = dict(master.timings)
        if best is None or tm["loop"] < best["loop"]:
            best = tm
    assert best is not None
    loop = best["loop"]
    sim_time = sc.final_time
    fmu_share = {k.split(".", 1)[1]: v / loop for k, v in best.items() if k.startswith("doStep.")}
    in_proc = min(in_process_loop(plant, ctl, mode, sim_time)[0] for _ in range(repeats))
    n_steps = sc.n_steps
    master_s = loop * (1.0 - sum(fmu_share.values()))
    return {"scenario": name, "master_loop": "C" if native else "Python", "step_size_s": sc.step_size,
            "simulated_s": sim_time,
            # per communication step: the FMI loop, its master part (getReal/setReal of every
            # instance, connections, recording) and the in-process loop
            "per_step_us": {"fmi_loop": loop / n_steps * 1e6, "master": master_s / n_steps * 1e6,
                            "in_process": in_proc / n_steps * 1e6},
            "fmi_loop_wall_s": loop, "wall_per_simulated_s": loop / sim_time,
            "real_time_factor": sim_time / loop,
            "share": {**{f"doStep {k}": v for k, v in fmu_share.items()},
                      "master (FMI get/set, recording)": 1.0 - sum(fmu_share.values())},
            "in_process_wall_s": in_proc, "in_process_real_time_factor": sim_time / in_proc,
            "fmi_over_in_process": loop / in_proc}


def _fmi_pair(fmu_dir: Path, name: str) -> tuple[Any, dict[str, dict[str, Any]], float]:
    """The scenario ``name``, its two instances' parameters, and ``Ta``."""
    sc, plant, ctl = _scenario_parts(name, fmu_dir, {})
    return sc, {"plant": plant, "controller": ctl}, float(ctl.get("Ta", 1e-3))


def _set_start_values(s: Any, variables: Mapping[str, Any], values: Mapping[str, Any]) -> None:
    """Set parameters by their FMI types through FMPy (``fmi2Set*`` in Initialization Mode)."""
    for n, value in values.items():
        v = variables[n]
        if v.type == "Real":
            s.setReal([v.valueReference], [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            s.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            s.setBoolean([v.valueReference], [bool(value)])
        else:
            s.setString([v.valueReference], [str(value)])


def fmpy_loop(fmu_dir: Path, name: str, steps: int, compiled: bool) -> dict[str, Any]:
    """A closed loop as a user writes it with plain FMPy (``FMU2Slave``: ``getReal`` and
    ``setReal`` of the connected variables by name, ``doStep`` of both, step ``Ta``), the
    FMUs' compiled path or (``compiled=False``) ``MAGLEV_FMI_COMPILED=0``; wall time per step
    over ``steps`` steps after :data:`WARMUP`."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    sc, params, Ta = _fmi_pair(fmu_dir, name)
    saved = os.environ.get("MAGLEV_FMI_COMPILED")
    os.environ["MAGLEV_FMI_COMPILED"] = "1" if compiled else "0"      # read at fmi2ExitInitializationMode
    work = Path(tempfile.mkdtemp(prefix="maglev-bench-"))
    slaves = {}
    try:
        for role in ("plant", "controller"):
            fmu = sc.instance(role).fmu
            md = read_model_description(str(fmu))
            assert md.coSimulation is not None                  # our FMUs are co-simulation FMUs
            s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(work / role)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=role)
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            variables = {v.name: v for v in md.modelVariables}
            _set_start_values(s, variables, params[role])
            s.exitInitializationMode()
            slaves[role] = (s, variables)
        (p, pv), (c, cv) = slaves["plant"], slaves["controller"]
        p2c = [(pv[n].valueReference, cv[n].valueReference) for n, v in pv.items()
               if v.causality == "output" and n in cv and cv[n].causality == "input"]
        c2p = [(cv[n].valueReference, pv[n].valueReference) for n, v in cv.items()
               if v.causality == "output" and n in pv and pv[n].causality == "input"]
        p_out, c_in = [a for a, _ in p2c], [b for _, b in p2c]
        c_out, p_in = [a for a, _ in c2p], [b for _, b in c2p]
        for k in range(WARMUP + steps):
            if k == WARMUP:
                t0 = _clock()
            c.setReal(c_in, p.getReal(p_out))
            p.setReal(p_in, c.getReal(c_out))
            c.doStep(k * Ta, Ta)
            p.doStep(k * Ta, Ta)
        per_step = (_clock() - t0) / steps
        for s, _ in slaves.values():
            s.terminate()
            s.freeInstance()
    finally:
        if saved is None:
            os.environ.pop("MAGLEV_FMI_COMPILED", None)
        else:
            os.environ["MAGLEV_FMI_COMPILED"] = saved
        shutil.rmtree(work, ignore_errors=True)
    return {"scenario": name, "Ta_s": Ta, "compiled_path": compiled, "per_step_us": per_step * 1e6,
            "steps": steps, "connections": len(p2c) + len(c2p)}


def _host_env(work: Path) -> dict[str, str]:
    """The C host's environment: ours without the settings of this process (Python, numba,
    ours), the interpreter of this environment first on ``PATH`` (the FMUs' runtime: the one
    with numpy, as a user's activated environment), an empty kernel cache."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MAGLEV_"))
           and k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MAGLEV_NUMBA_CACHE_DIR"] = str(work / "cache")
    return env


def _c_host_plan(fmus: Mapping[str, Path], work: Path, params: Mapping[str, Mapping[str, Any]],
                 steps: int, Ta: float | None = None) -> tuple[Path, float, float]:
    """The C host's plan for the plant and controller ``fmus`` (extracted into ``work``): their
    parameters, every connection by name, ``plant.Y`` recorded, ``steps`` steps of ``Ta`` (the
    controller's default without one).  Returns the plan, the extraction's wall time, ``Ta``."""
    from ..scenario import read_interface

    ifaces: dict[str, Any] = {}
    lines: list[str] = []
    t0 = _clock()
    for role, fmu in fmus.items():
        iface = ifaces[role] = read_interface(fmu)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(work / role)
        lines.append(f"fmu {role} {work / role} {iface.model_identifier} {iface.guid}")
    extract_s = _clock() - t0
    for role, values in params.items():
        for n, value in values.items():
            v = ifaces[role].variables[n]
            kind = {"Real": "real", "Integer": "integer", "Enumeration": "integer", "String": "string"}.get(v.type)
            if kind is None:
                raise ValueError(f"the C host sets no {v.type} parameter ({role}.{n})")
            lines.append(f"{kind} {role} {v.value_reference} {' '.join(str(value).split())}")
    pv, cv = ifaces["plant"].variables, ifaces["controller"].variables
    Ta = float(cv["Ta"].start) if Ta is None else Ta
    for src, dst, sv, dv in (("plant", "controller", pv, cv), ("controller", "plant", cv, pv)):
        for n, v in sv.items():
            if v.causality == "output" and n in dv and dv[n].causality == "input" and v.kind == "float":
                lines.append(f"connect {src} {v.value_reference} {dst} {dv[n].value_reference}")
    lines.append(f"record plant {pv['Y'].value_reference}")
    lines.append(f"run {steps} {Ta!r}")
    plan = work / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan, extract_s, Ta


def c_host_loop(exe: Path, fmu_dir: Path, name: str, steps: int, compiled: bool) -> dict[str, Any]:
    """The closed loop ``name`` (its parameters, step ``Ta``) in the C host ``tests/c_host/fmu_host.c``
    (one ``fmi2GetReal``/``fmi2SetReal`` per connection, as that host does), the FMUs'
    compiled path or ``MAGLEV_FMI_COMPILED=0``: the host's own wall time per step (its
    ``#loop`` line: the steps after its first ten)."""
    sc, params, Ta = _fmi_pair(fmu_dir, name)
    work = Path(tempfile.mkdtemp(prefix="maglev-bench-"))
    try:
        plan, _, _ = _c_host_plan({role: sc.instance(role).fmu for role in ("plant", "controller")}, work, params,
                                  steps + 10, Ta)
        env = _host_env(work)
        if not compiled:
            env["MAGLEV_FMI_COMPILED"] = "0"
        done = subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env=env, timeout=900,
                              check=False)
        loop = [r for r in done.stdout.splitlines() if r.startswith("#loop,")]
        if done.returncode != 0 or not loop:
            raise RuntimeError(f"C host failed (exit status {done.returncode}): {done.stderr.strip()[-2000:]}")
        _, n, seconds = loop[0].split(",")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {"scenario": name, "Ta_s": Ta, "compiled_path": compiled, "per_step_us": float(seconds) / int(n) * 1e6,
            "steps": int(n)}


#: a fresh process: plain FMPy, plant + controller, initialize, 10 steps of Ta (argv: plant, controller)
COLD_START_SCRIPT = r"""
import time
t0 = time.perf_counter()
import json, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
t_import = time.perf_counter()
slaves = []
for path, name in ((sys.argv[1], "plant"), (sys.argv[2], "controller")):
    md = read_model_description(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slaves.append((s, {v.name: v for v in md.modelVariables}))
t_extract = time.perf_counter()
for s, _ in slaves:
    s.instantiate()
t_inst = time.perf_counter()
jit = sys.modules.get("maglev_shaft._jit")
stats = getattr(jit, "cache_stats", lambda: {})
after_instantiate = stats()
for s, _ in slaves:
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
t_init = time.perf_counter()
(p, pv), (c, cv) = slaves
Ta = c.getReal([cv["Ta"].valueReference])[0]
p2c = [(pv[n].valueReference, cv[n].valueReference) for n, v in pv.items()
       if v.causality == "output" and n in cv and cv[n].causality == "input"]
c2p = [(cv[n].valueReference, pv[n].valueReference) for n, v in cv.items()
       if v.causality == "output" and n in pv and pv[n].causality == "input"]
steps = []
for k in range(10):
    ts = time.perf_counter()
    c.setReal([b for _, b in p2c], p.getReal([a for a, _ in p2c]))
    p.setReal([b for _, b in c2p], c.getReal([a for a, _ in c2p]))
    c.doStep(k * Ta, Ta)
    p.doStep(k * Ta, Ta)
    steps.append(time.perf_counter() - ts)
t_end = time.perf_counter()
rest = sorted(steps[1:])
print(json.dumps({"import_s": t_import - t0, "extract_s": t_extract - t_import,
                  "instantiate_s": t_inst - t_extract, "initialize_s": t_init - t_inst,
                  "first_step_s": steps[0], "steady_step_s": rest[len(rest) // 2],
                  "total_s": t_end - t0, "Ta_s": Ta, "connections": len(p2c) + len(c2p),
                  "Y": p.getReal([pv["Y"].valueReference])[0],
                  "after_instantiate": after_instantiate, "kernels": stats(),
                  "cpu_name": os.environ.get("NUMBA_CPU_NAME")}))
"""

#: (mode, plant FMU, controller FMU) of the cold-start measurement
COLD_START_PAIRS = (("current", "ShaftPlantCurrent", "ShaftControllerCurrent"),
                    ("voltage", "ShaftPlantVoltage", "ShaftControllerVoltage"))


def _fresh_env(user_cache: Path) -> dict[str, str]:
    """The caller's environment without numba or kernel settings, with an empty kernel cache."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "MAGLEV_"))}
    env["MAGLEV_NUMBA_CACHE_DIR"] = str(user_cache)
    return env


def cold_start_once(plant: Path, controller: Path, env: Mapping[str, str] | None = None,
                    cwd: Path | None = None) -> dict[str, Any]:
    """Run :data:`COLD_START_SCRIPT` once in a fresh process; its measurements, plus the process's
    own wall time (``process_s``: interpreter start and exit included).

    Raises
    ------
    RuntimeError
        If the process fails.
    """
    plant, controller = Path(plant).resolve(), Path(controller).resolve()   # the process runs elsewhere
    with tempfile.TemporaryDirectory(prefix="maglev_cold_") as tmp:
        t0 = _clock()
        done = subprocess.run([sys.executable, "-c", COLD_START_SCRIPT, str(plant), str(controller)],
                              cwd=cwd or tmp, env=dict(env) if env is not None else _fresh_env(Path(tmp) / "cache"),
                              capture_output=True, text=True, timeout=900, check=False)
        wall = _clock() - t0
    if done.returncode != 0:
        raise RuntimeError(f"cold start of {plant.name} + {controller.name} failed "
                           f"(exit status {done.returncode}): {done.stderr.strip()[-2000:]}")
    res = json.loads(done.stdout.strip().splitlines()[-1])
    res["process_s"] = wall
    return res


def _c_host_exe(work: Path) -> Path | None:
    """``tests/c_host/fmu_host.c`` compiled into ``work`` (None without the source or a compiler)."""
    source = Path(__file__).resolve().parents[2] / "tests" / "c_host" / "fmu_host.c"
    cc = shutil.which("cc") or shutil.which("gcc")
    if not source.is_file() or cc is None:
        return None
    exe = work / "fmu_host"
    done = subprocess.run([cc, "-std=c99", "-O1", "-o", str(exe), str(source), "-ldl"],
                          capture_output=True, text=True, check=False)
    return exe if done.returncode == 0 else None


def _c_host_cold(exe: Path, plant: Path, controller: Path, work: Path) -> dict[str, Any]:
    """Wall time of the C host process: extract, load, instantiate, initialize, 10 steps of Ta."""
    plan, extract_s, _ = _c_host_plan({"plant": plant, "controller": controller}, work, {}, 10)
    env = _host_env(work)
    t0 = _clock()
    done = subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env=env, timeout=900,
                          check=False)
    wall = _clock() - t0
    rows = [r for r in done.stdout.splitlines() if r and not r.startswith("#")]
    # a crash after every instance was freed (PythonFMU 0.7's Py_Finalize) still gives the time
    if done.returncode != 0 and not (len(rows) == 11 and "#freed" in done.stdout):
        raise RuntimeError(f"C host failed (exit status {done.returncode}): {done.stderr.strip()[-2000:]}")
    return {"extract_s": extract_s, "process_s": wall, "total_s": extract_s + wall,
            "exit_status": done.returncode, "compiled_into_user_cache": (work / "cache").exists()}


def cold_start(fmu_dir: Path, repeats: int = 3, c_host: bool = True) -> dict[str, Any]:
    """Cold start of plant + controller, current and voltage pairs (module docstring): the
    median of ``repeats`` fresh processes and each run's split."""
    fmu_dir = Path(fmu_dir).resolve()      # the fresh processes run in temporary folders
    out: dict[str, Any] = {"repeats": repeats, "fmpy": [], "c_host": []}
    with tempfile.TemporaryDirectory(prefix="maglev_cold_") as tmp:
        exe = _c_host_exe(Path(tmp)) if c_host else None
        for mode, plant, ctl in COLD_START_PAIRS:
            runs = [cold_start_once(fmu_dir / f"{plant}.fmu", fmu_dir / f"{ctl}.fmu") for _ in range(repeats)]
            best = sorted(runs, key=lambda r: r["total_s"])[len(runs) // 2]
            out["fmpy"].append({"mode": mode, **{k: v for k, v in best.items()},
                                "total_s_all": [r["total_s"] for r in runs],
                                "compiled": sum(r["kernels"].get("compiled", 0) for r in runs)})
            if exe is not None:
                hruns = []
                for i in range(repeats):
                    work = Path(tmp) / f"{mode}{i}"
                    work.mkdir()
                    try:
                        hruns.append(_c_host_cold(exe, fmu_dir / f"{plant}.fmu", fmu_dir / f"{ctl}.fmu", work))
                    except RuntimeError as exc:
                        out["c_host_error"] = str(exc)
                        break
                if hruns:
                    med = sorted(hruns, key=lambda r: r["total_s"])[len(hruns) // 2]
                    out["c_host"].append({"mode": mode, **med, "total_s_all": [r["total_s"] for r in hruns]})
    return out


def run_benchmarks(fmu_dir: Path, samples: int = 2000, repeats: int = 3,
                   progress: Callable[[str], None] | None = None, loop_seconds: float = 1.0
                   ) -> dict[str, Any]:
    """Run every benchmark; returns a JSON-ready dict.

    ``samples`` controller/plant steps per measurement; closed loops over ``loop_seconds`` of
    simulated time, best of ``repeats``.
    """
    say = progress or (lambda s: None)
    from maglev_shaft._jit import JIT_ENABLED

    say("cold start (fresh processes)")
    cold = cold_start(fmu_dir, repeats=repeats)

    res: dict[str, Any] = {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                                       "processor": platform.processor(), "cpus": os.cpu_count()},
                           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                           "compiled_kernels": JIT_ENABLED, "cold_start": cold}
    res["controller"] = []
    for name, mode in (("fig2-mean", "current"), ("fig4", "voltage")):
        for n_sub in (1, 11):
            if mode == "voltage" and n_sub == 1:
                n_sub = 2       # the voltage controller needs a flux sub-grid
            say(f"controller {mode} n_sub={n_sub}")
            res["controller"].append({"mode": mode, **_controller_bench(fmu_dir, name, mode, n_sub, samples)})
    say("plant")
    res["plant"] = _plant_bench(fmu_dir, samples)
    res["closed_loop"] = []
    # 1 s of simulated time (the scenarios' own 0.1 s / 15 ms are too short to time reliably;
    # after the moves the loop keeps hovering under the same controller)
    for name, mode, stop in (("fig2-mean", "current", loop_seconds), ("fig4", "voltage", loop_seconds)):
        for native in (True, False):
            say(f"closed loop {name} ({'C' if native else 'Python'} master loop)")
            res["closed_loop"].append(_loop_bench(fmu_dir, name, mode, stop, repeats, native))
    # the FMUs where users call them: a plain FMPy loop and the C host, compiled path and Python path
    steps = int(round(loop_seconds / 1e-3))
    paths: dict[str, Any] = {"fmpy": [], "c_host": []}
    res["fmi_paths"] = paths
    for name in ("fig2-mean", "fig4"):
        for compiled in (True, False):
            say(f"plain FMPy loop {name} ({'compiled' if compiled else 'Python'} path)")
            paths["fmpy"].append(fmpy_loop(fmu_dir, name, steps, compiled))
    work = Path(tempfile.mkdtemp(prefix="maglev-bench-"))
    try:
        exe = _c_host_exe(work)
        if exe is None:
            paths["c_host_error"] = "no C compiler (cc) or tests/c_host/fmu_host.c not found"
        else:
            for name in ("fig2-mean", "fig4"):
                for compiled in (True, False):
                    say(f"C host loop {name} ({'compiled' if compiled else 'Python'} path)")
                    try:
                        paths["c_host"].append(c_host_loop(exe, fmu_dir, name, steps, compiled))
                    except RuntimeError as exc:
                        paths["c_host_error"] = str(exc)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return res


def format_table(res: Mapping[str, Any]) -> str:
    """The benchmark as a plain-text table."""
    L = [f"machine: {res['machine']['platform']}, Python {res['machine']['python']}, "
         f"compiled kernels: {'on' if res.get('compiled_kernels') else 'off (MAGLEV_JIT=0 or no numba)'}", ""]
    L.append("controller at a sample            compute median/p99/max [us]   FMU doStep median/p99/max [us]   p99/Ta"
             "   doStep between samples median/p99 [us]")
    for c in res["controller"]:
        a, b = c["compute"], c["fmu_doStep"]
        off = c.get("fmu_doStep_between_samples")
        L.append(f"  {c['mode']:<7} Ta={c['Ta_s'] * 1e3:.1f} ms n_sub={c['n_sub']:<3}     "
                 f"{a['median_us']:7.1f} {a['p99_us']:7.1f} {a['max_us']:8.1f}      "
                 f"{b['median_us']:7.1f} {b['p99_us']:7.1f} {b['max_us']:8.1f}        "
                 f"{b['p99_us'] * 1e-6 / c['Ta_s'] * 100:5.1f} %"
                 + (f"        {off['median_us']:5.1f} {off['p99_us']:6.1f}" if off else ""))
    L.append("  (compute: DiscreteFlatnessController.step in process, Python around the compiled sample)")
    p = res["plant"]
    s = p["per_1ms_of_simulated_time"]
    L.append("")
    L.append(f"plant doStep per 1 ms simulated: median {s['median_us']:.1f} us, p99 {s['p99_us']:.1f} us; "
             f"position error vs reference {p['position_error_vs_reference_m']:.2e} m")
    L.append("")
    L.append("closed loop (step = Ta)   master loop   wall/sim s   real-time factor   in-process RTF   FMI/in-process"
             "   shares")
    for c in res["closed_loop"]:
        shares = ", ".join(f"{k} {v * 100:.0f} %" for k, v in c["share"].items())
        L.append(f"  {c['scenario']:<10}              {c.get('master_loop', 'Python'):<6}   "
                 f"{c['wall_per_simulated_s']:7.3f}      "
                 f"{c['real_time_factor']:8.1f}x          {c['in_process_real_time_factor']:6.1f}x          "
                 f"{c['fmi_over_in_process']:5.2f}   {shares}")
    for c in res["closed_loop"]:
        ps = c.get("per_step_us")
        if ps:
            L.append(f"  {c['scenario']:<10} ({c.get('master_loop', 'Python')} master loop) per step: FMI loop "
                     f"{ps['fmi_loop']:.1f} us, of which master {ps['master']:.1f} us; in process "
                     f"{ps['in_process']:.1f} us")
    paths = res.get("fmi_paths")
    if paths:
        L.append("")
        L.append("the FMUs' own loops, plant + controller, step Ta [us per step]   compiled path   Python path"
                 " (MAGLEV_FMI_COMPILED=0)   ratio")
        for host, label in (("fmpy", "plain FMPy FMU2Slave"), ("c_host", "C host tests/c_host")):
            by = {(r["scenario"], r["compiled_path"]): r["per_step_us"] for r in paths.get(host, [])}
            for name in dict.fromkeys(n for n, _ in by):
                fast, slow = by.get((name, True)), by.get((name, False))
                if fast is not None and slow is not None:
                    L.append(f"  {label:<22} {name:<10}                        {fast:8.1f}      {slow:8.1f}"
                             f"                          {slow / fast:5.1f}x")
        if paths.get("c_host_error"):
            L.append(f"  C host: {paths['c_host_error'].splitlines()[0]}")
    cold = res.get("cold_start")
    if cold:
        L.append("")
        L.append(f"cold start, fresh process, plant + controller, initialize, first 10 steps of Ta "
                 f"(median of {cold['repeats']}) [s]:")
        L.append("  host   mode      total   import  extract  instantiate  initialize  first step  "
                 "steady step [us]  compiled  process (start + exit incl.)")
        for c in cold["fmpy"]:
            L.append(f"  FMPy   {c['mode']:<8} {c['total_s']:6.3f}   {c['import_s']:6.3f}   {c['extract_s']:6.3f}"
                     f"       {c['instantiate_s']:6.3f}      {c['initialize_s']:6.3f}      "
                     f"{c['first_step_s']:6.3f}     {c['steady_step_s'] * 1e6:8.0f}          {c['compiled']:<8}  "
                     f"{c['process_s']:6.3f}")
        for c in cold["c_host"]:
            status = "" if not c["exit_status"] else f", exit status {c['exit_status']} after freeing"
            L.append(f"  C host {c['mode']:<8} {c['total_s']:6.3f}            {c['extract_s']:6.3f}"
                     f"       (host process {c['process_s']:.3f} s in total{status})")
        if cold.get("c_host_error"):
            L.append(f"  C host: {cold['c_host_error'].splitlines()[0]}")
    return "\n".join(L)


#: the lines between which ``orchestrate bench --readme`` writes :func:`format_readme`
README_BEGIN = "<!-- orchestrate bench --readme: begin (generated, do not edit) -->"
README_END = "<!-- orchestrate bench --readme: end -->"


def format_readme(res: Mapping[str, Any]) -> str:
    """The README's benchmark table (Markdown) of one run ``res``, with its machine and date."""
    ctl = {(c["mode"], c["n_sub"]): c for c in res["controller"]}
    loops = {(c["scenario"], c.get("master_loop", "Python")): c for c in res["closed_loop"]}
    m = res["machine"]
    rows = [(f"One `orchestrate bench` run, {res.get('date', 'date not recorded')}, {m['platform']}, "
             f"Python {m['python']}", "")]
    for name in ("fig2-mean", "fig4"):
        c, p = loops.get((name, "C")), loops.get((name, "Python"))
        if c is not None:
            rows.append((f"closed loop `{name}` through the master, step Ta: per step / real-time factor / "
                         "FMI over in process",
                         f"{c['per_step_us']['fmi_loop']:.1f} us / {c['real_time_factor']:.0f}x / "
                         f"{c['fmi_over_in_process']:.2f}"))
        if c is not None and p is not None:
            rows.append((f"the master's own part per communication point, `{name}`: C loop / Python loop",
                         f"{c['per_step_us']['master']:.1f} / {p['per_step_us']['master']:.1f} us"))
    for mode, n_sub in (("current", 11), ("voltage", 11)):
        c = ctl.get((mode, n_sub))
        if c is not None:
            b, off = c["fmu_doStep"], c.get("fmu_doStep_between_samples", {})
            rows.append((f"{mode} controller `doStep` at a sample, n_sub = {n_sub}, Ta = {c['Ta_s'] * 1e3:g} ms: "
                         "median / p99 (p99 of Ta) / between samples",
                         f"{b['median_us']:.1f} / {b['p99_us']:.1f} us ({b['p99_us'] * 1e-4 / c['Ta_s']:.1f} %) / "
                         f"{off.get('median_us', float('nan')):.1f} us"))
    s = res["plant"]["per_1ms_of_simulated_time"]
    rows.append(("plant `doStep` per 1 ms simulated: median / p99", f"{s['median_us']:.1f} / {s['p99_us']:.1f} us"))
    for host, label in (("fmpy", "plain FMPy `FMU2Slave` loop"), ("c_host", "C host (`tests/c_host`)")):
        by = {(r["scenario"], r["compiled_path"]): r["per_step_us"] for r in res.get("fmi_paths", {}).get(host, [])}
        if ("fig2-mean", True) in by and ("fig2-mean", False) in by:
            rows.append((f"{label}, `fig2-mean` per step: compiled path / Python path (`MAGLEV_FMI_COMPILED=0`)",
                         f"{by['fig2-mean', True]:.1f} / {by['fig2-mean', False]:.1f} us"))
    cold = {c["mode"]: c for c in res.get("cold_start", {}).get("fmpy", [])}
    if cold:
        rows.append(("cold start, fresh process, FMPy, plant + controller, 10 steps: current / voltage pair",
                     " / ".join(f"{cold[k]['total_s']:.2f} s" for k in ("current", "voltage") if k in cold)))
    lines = ["| " + rows[0][0] + " | |", "|---|---|"]
    lines += [f"| {what} | {value} |" for what, value in rows[1:]]
    return "\n".join(lines)


def update_readme(res: Mapping[str, Any], readme: Path) -> Path:
    """Replace the block between :data:`README_BEGIN` and :data:`README_END` in ``readme`` by
    :func:`format_readme` of ``res`` (``ValueError`` without both lines)."""
    text = readme.read_text()
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"{readme} has no block between {README_BEGIN!r} and {README_END!r}")
    head = text[:start + len(README_BEGIN)]
    readme.write_text(head + "\n" + format_readme(res) + "\n" + text[end:])
    return readme


def write_json(res: Mapping[str, Any], path: Path) -> Path:
    """Write the benchmark as JSON."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2) + "\n")
    return path
