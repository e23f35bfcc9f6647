"""Generic fixed-step co-simulation master on FMPy's FMU classes (FMI 2.0 and 3.0).

The master knows nothing about the shaft: it runs any :class:`~orchestrator.scenario.Scenario`.

Algorithm (Jacobi, integer step counter)
----------------------------------------
With ``h = step_size`` and ``K = n_steps``, for ``k = 0, 1, ..., K`` at ``t_k = k * h``
(computed as ``k * h``, never accumulated):

1. read the outputs of every instance (one ``getReal``/``getFloat64`` call per instance and
   FMI type, for all value references needed: connected and recorded outputs);
2. set every connected input from its source output (one ``setReal`` call per instance;
   through a declared mapping of :mod:`orchestrator.mapping` as ``a * output + b``, with
   ``a`` and ``b`` precomputed; FMUs used under their own names take the plain copy);
3. apply the events due at step ``k`` (tunable parameters and unconnected inputs), and the
   value at ``k`` of each signal given to :class:`Master` (``signals``: a test signal written
   into an unconnected input, or added to a connected one after its copy in 2.; the
   excitation of ``orchestrate margins``, docs/design.md section 11);
4. record the row ``t_k``: outputs as read in 1., recorded non-outputs (inputs, parameters,
   locals) read after 2.-3., i.e. the values in effect over ``[t_k, t_k + h)``;
5. if ``k < K``: ``doStep(t_k, h)`` on every instance, in scenario order.

So every input sees the outputs of the previous communication point (Jacobi), as the
timing contract of docs/design.md section 7 needs.  Where a run allows it (FMI 2.0 Real
blocks, no mapping, no signal, no call logger) the steps without an event run this loop in C
(:mod:`orchestrator.native_loop`: the same calls in the same order on the same buffers, so the
same results; ``native=False`` or ``MAGLEV_MASTER_LOOP=python`` keep Python).  The run ends at ``t_K = K * h`` exactly,
after recording it.  Any FMI call returning a status worse than ``warning`` raises
:class:`~orchestrator.errors.FmuCallError` naming the instance, the time and the FMU's last
logged error; every instance is terminated and freed in ``finally``, and the recorder closed
(CSV complete up to the last good point, ``.mat`` written).  The FMI calls themselves are in
:mod:`orchestrator.fmi_access`, the work-arounds for PythonFMU in
:mod:`orchestrator.pythonfmu_quirks`.

Before anything is instantiated the scenario is re-checked against the FMUs
(:func:`~orchestrator.scenario.check_compatibility`: step grid, and what each FMU declares in
its tool annotation: its sampling period divisible by the step, its fingerprints equal to the
others'), and the caller's pre-run checks run (``checks``: e.g.
:func:`orchestrator.paper.clearance.clearance_warnings`, which the run-and-analyse layer passes;
warnings only).  Each FMU file is extracted once into a temporary folder
that is removed at the end.  FMU log messages go to the :mod:`logging` logger
``orchestrator.fmu.<instance>``.
"""
from __future__ import annotations

import logging
import shutil
import signal
import tempfile
import threading
import time as _time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import Interrupted, MasterError
from .fmi_access import Block, FmuInstance, blocks, call_error, fmi2_callbacks
from .fmu_interface import Value, VariableInfo, read_interface
from .mapping import connection_transform, fmu_value, mapped_interface
from .native_loop import NativeLoop, library
from .provenance import column_units, write_run_files
from .pythonfmu_quirks import remove_resources_from_sys_path
from .recorder import Recorder
from .results import ResultStage, failure_reason
from .run_result import RunResult, result_paths
from .scenario import Scenario, VariableRef, check_compatibility

__all__ = ["ProgressCallback", "PreRunCheck", "RunResult", "Master", "run_scenario", "result_paths", "failure_reason"]

log = logging.getLogger(__name__)

#: ``progress(k, K)``: called with ``k = 0`` before the first step and after every step.
ProgressCallback = Callable[[int, int], None]

#: ``check(scenario, interfaces) -> warning lines``: run before the first step with the
#: interfaces as the scenario sees them (mapped names); what the FMUs' physics makes of the
#: scenario (a touchdown ahead, ...), which the generic master does not know.
PreRunCheck = Callable[[Scenario, Mapping[str, Any]], list[str]]


class Master:
    """Runs one scenario (create, then call :meth:`run` once).

    Parameters
    ----------
    scenario : Scenario
        From :func:`~orchestrator.scenario.load_scenario`.
    out_dir : Path or str, optional
        Results go to ``<out_dir>/<scenario name>/<scenario name>.csv`` and ``.mat``;
        ``None``: in memory only (:attr:`RunResult.data`).
    progress : ProgressCallback, optional
        Called as ``progress(k, K)`` (see :data:`ProgressCallback`).
    flush_every : int
        CSV flush interval in rows (default 1: every row).
    folder : Path or str, optional
        Write the files into this existing folder as they are (the caller stages them, e.g.
        :func:`orchestrator.paper.analysis.run_into`); instead of ``out_dir``.
    checks : sequence of PreRunCheck
        Run before the first step; their lines are logged as warnings (see :data:`PreRunCheck`).
    native : bool
        Run the communication points that allow it in the C loop of
        :mod:`orchestrator.native_loop` (default): the same FMI calls on the same buffers, at
        the cost of the calls; ``False`` (or ``MAGLEV_MASTER_LOOP=python``): all in Python.

    With ``out_dir`` the files are written into a temporary folder next to
    ``<out_dir>/<name>`` and moved there when the run is complete
    (:class:`orchestrator.results.ResultStage`); a failed or interrupted run leaves the previous
    results as they were and its own, if it recorded any row, in ``<out_dir>/<name>.incomplete``.
    """

    def __init__(self, scenario: Scenario, out_dir: Path | str | None = None, *,
                 progress: ProgressCallback | None = None, flush_every: int = 1,
                 timing: bool = False, step_samples: bool = False,
                 folder: Path | str | None = None,
                 signals: Mapping[str, NDArray[np.float64]] | None = None,
                 checks: Sequence[PreRunCheck] = (), native: bool = True) -> None:
        self.scenario = scenario
        #: run the steps the C loop may run there (:mod:`orchestrator.native_loop`); ``False``:
        #: every step in Python
        self.native = native
        self.checks = tuple(checks)
        #: ``{"instance.input": values at t_0, ..., t_K}``: written into an unconnected input,
        #: added to a connected one (module docstring, step 3)
        self.signals = {k: np.asarray(v, dtype=float) for k, v in (signals or {}).items()}
        for key, values in self.signals.items():
            if values.shape != (scenario.n_steps + 1,):
                raise ValueError(f"signal {key}: {values.shape[0] if values.ndim else 0} values for "
                                 f"{scenario.n_steps + 1} communication points")
        #: with ``timing``: seconds spent in each instance's doStep and in the whole loop
        self.timing = timing or step_samples
        self.timings: dict[str, float] = {}
        #: with ``step_samples``: every doStep duration [s] per instance (benchmarks)
        self.step_samples: dict[str, list[float]] | None = {} if step_samples else None
        self.csv_path: Path | None = None
        self.mat_path: Path | None = None
        self._stage_dest: Path | None = None
        if folder is not None:
            if out_dir is not None:
                raise ValueError("give out_dir or folder, not both")
            self.csv_path = Path(folder) / f"{scenario.name}.csv"
            self.mat_path = Path(folder) / f"{scenario.name}.mat"
        elif out_dir is not None:
            self.csv_path, self.mat_path = result_paths(out_dir, scenario.name)
            self._stage_dest = self.csv_path.parent
        self.progress = progress
        self.flush_every = flush_every
        self.provenance_path: Path | None = None

    # ------------------------------------------------------------------ public
    def run(self) -> RunResult:
        """Run the scenario to its stop time.

        Returns
        -------
        RunResult

        Raises
        ------
        ScenarioError
            If the FMUs do not fit the scenario (checked before instantiation).
        FmuCallError
            If an FMI call fails (status discard, error, fatal).  ``exc.result`` holds the
            partial :class:`RunResult`.
        MasterError
            For other failures of the run (e.g. an FMU asks to terminate, the stop time is
            not reached).
        """
        sc = self.scenario
        wall0 = _time.perf_counter()
        interfaces = {inst.name: mapped_interface(read_interface(inst.fmu), inst.mapping)
                      for inst in sc.instances}
        check_compatibility(sc, interfaces)
        for check in self.checks:                            # e.g. a touchdown ahead, not an error
            for warning in check(sc, interfaces):
                log.warning("%s", warning)
        log.info("scenario %s: %d instance(s), %d steps of %g s to t = %g s", sc.name,
                 len(sc.instances), sc.n_steps, sc.step_size, sc.final_time)

        csv_path, mat_path = self.csv_path, self.mat_path
        stage = None
        if self._stage_dest is not None and csv_path is not None and mat_path is not None:
            stage = ResultStage(self._stage_dest, csv_path.name)
            csv_path, mat_path = stage.path / csv_path.name, stage.path / mat_path.name
        tmp = Path(tempfile.mkdtemp(prefix="orchestrate-"))
        instances: list[FmuInstance] = []
        recorder: Recorder | None = None
        failure: BaseException | None = None
        self._steps_done = 0
        self._last_time = float("nan")
        try:
            unzipped: dict[Path, Path] = {}
            from fmpy import extract

            from .archives import check_archive

            for spec in sc.instances:
                if spec.fmu not in unzipped:
                    target = tmp / f"{len(unzipped)}_{spec.fmu.stem}"
                    check_archive(spec.fmu)           # no '..', absolute or link entries; bounded
                    unzipped[spec.fmu] = Path(extract(str(spec.fmu), unzipdir=str(target)))
                instances.append(FmuInstance(spec.name, interfaces[spec.name], unzipped[spec.fmu]))
            units = column_units(sc, interfaces)
            recorder = Recorder([str(r) for r in sc.record], csv_path, mat_path,
                                capacity=sc.n_steps + 1, flush_every=self.flush_every,
                                units=[u for _, u, _ in units])
            if csv_path is not None:  # next to the CSV: resolved scenario, units, provenance
                self.provenance_path = write_run_files(sc, interfaces, csv_path.parent).provenance
            self._initialize(instances)
            self._loop(instances, recorder)
        except BaseException as exc:
            failure = exc
            raise
        finally:
            for inst in reversed(instances):
                inst.free()
            try:
                if recorder is not None:
                    recorder.close()
            except Exception as exc:  # noqa: BLE001 - keep the original failure
                log.error("writing the results failed: %s", exc)
                if failure is None:
                    failure = MasterError(f"writing the results failed: {exc}")
            remove_resources_from_sys_path([inst.unzipdir for inst in instances])
            shutil.rmtree(tmp, ignore_errors=True)
            if stage is not None:
                if failure is None:
                    stage.commit()
                else:
                    stage.abandon(failure_reason(failure))
                csv_path, mat_path = stage.relocate(csv_path), stage.relocate(mat_path)
                self.provenance_path = stage.relocate(self.provenance_path)
            result = RunResult(
                scenario=sc.name,
                reached_time=self._last_time,
                n_steps=self._steps_done,
                csv_path=csv_path, mat_path=mat_path,
                wall_time=_time.perf_counter() - wall0,
                data=recorder.as_dict() if recorder is not None else {},
                completed=failure is None, provenance_path=self.provenance_path)
            if isinstance(failure, (MasterError, Interrupted)):
                failure.result = result
        if failure is not None:  # writing the results failed after a complete run
            raise failure
        log.info("scenario %s: reached t = %g s in %d steps, %.3f s wall time", sc.name,
                 result.reached_time, result.n_steps, result.wall_time)
        return result

    # ------------------------------------------------------------------ internals
    def _initialize(self, instances: list[FmuInstance]) -> None:
        sc = self.scenario
        cb = None if all(i.fmi3 for i in instances) else fmi2_callbacks()
        self._callbacks = cb  # must outlive the instances
        for inst, spec in zip(instances, sc.instances, strict=True):
            try:
                inst.instantiate(cb)
                inst.enter_initialization(sc.final_time)
                for pname, value in spec.parameters.items():
                    inst.set_value(inst.iface.variables[pname], fmu_value(spec.mapping, pname, value))
                inst.exit_initialization()
            except MasterError:
                raise
            except Exception as exc:  # noqa: BLE001
                raise call_error(inst, exc, "during initialization", None) from None
        self._wire(instances)

    def _wire(self, instances: list[FmuInstance]) -> None:
        """Build the I/O blocks, the connection copies and the recording gathers."""
        sc = self.scenario
        by_name = {i.name: i for i in instances}

        def var(ref: VariableRef) -> VariableInfo:
            try:
                return by_name[ref.instance].iface.variables[ref.name]
            except KeyError:
                raise MasterError(f"unknown variable {ref}") from None

        need_out: dict[str, list[VariableInfo]] = {i.name: [] for i in instances}
        need_in: dict[str, list[VariableInfo]] = {i.name: [] for i in instances}
        need_post: dict[str, list[VariableInfo]] = {i.name: [] for i in instances}

        def add(table: dict[str, list[VariableInfo]], ref: VariableRef) -> None:
            v = var(ref)
            if v not in table[ref.instance]:
                table[ref.instance].append(v)

        for c in sc.connections:
            add(need_out, c.source)
            add(need_in, c.target)
        for ref in sc.record:
            add(need_out if var(ref).causality == "output" else need_post, ref)
        out_b: dict[str, dict[str, Block]] = {}
        in_b: dict[str, dict[str, Block]] = {}
        post_b: dict[str, dict[str, Block]] = {}
        for inst in instances:
            out_b[inst.name] = blocks(inst, need_out[inst.name])
            in_b[inst.name] = blocks(inst, need_in[inst.name])
            post_b[inst.name] = blocks(inst, need_post[inst.name])
            inst.out_blocks = list(dict.fromkeys(out_b[inst.name].values()))
            inst.in_blocks = list(dict.fromkeys(in_b[inst.name].values()))
            inst.post_blocks = list(dict.fromkeys(post_b[inst.name].values()))

        # connections grouped per (target block, source block) -> one fancy-index copy each;
        # connections through a declared mapping (orchestrator.mapping) get dst = a * src + b
        maps = {spec.name: spec.mapping for spec in sc.instances}
        routes: dict[tuple[int, int, bool], tuple[Block, Block, list[int], list[int], list[tuple[float, float]]]] = {}
        for c in sc.connections:
            sblock = out_b[c.source.instance][c.source.name]
            dblock = in_b[c.target.instance][c.target.name]
            ab = connection_transform(maps[c.source.instance].get(c.source.name),
                                      maps[c.target.instance].get(c.target.name))
            key = (id(dblock), id(sblock), ab is not None)
            entry = routes.setdefault(key, (dblock, sblock, [], [], []))
            entry[2].append(dblock.index[c.target.name])
            entry[3].append(sblock.index[c.source.name])
            entry[4].append(ab or (1.0, 0.0))
        self._routes = [(d.view, np.array(di, dtype=np.intp), s.view, np.array(si, dtype=np.intp))
                        for (_, _, mapped), (d, s, di, si, _) in routes.items() if not mapped]
        self._xroutes = [(d.view, np.array(di, dtype=np.intp), s.view, np.array(si, dtype=np.intp),
                          np.array([f for f, _ in ab]), np.array([o for _, o in ab]))
                         for (_, _, mapped), (d, s, di, si, ab) in routes.items() if mapped]

        gathers: dict[tuple[int, bool], tuple[Block, list[int], list[int], list[tuple[float, float]]]] = {}
        for col, ref in enumerate(sc.record):
            table = out_b if var(ref).causality == "output" else post_b
            block = table[ref.instance][ref.name]
            ab = connection_transform(maps[ref.instance].get(ref.name), None)  # FMU -> scenario
            entry = gathers.setdefault((id(block), ab is not None), (block, [], [], []))
            entry[1].append(block.index[ref.name])
            entry[2].append(col)
            entry[3].append(ab or (1.0, 0.0))
        self._gathers = [(b.view, np.array(bi, dtype=np.intp), np.array(ci, dtype=np.intp))
                         for (_, mapped), (b, bi, ci, _) in gathers.items() if not mapped]
        self._xgathers = [(b.view, np.array(bi, dtype=np.intp), np.array(ci, dtype=np.intp),
                           np.array([f for f, _ in ab]), np.array([o for _, o in ab]))
                          for (_, mapped), (b, bi, ci, ab) in gathers.items() if mapped]

        # test signals: added to connected inputs after their copy, written into open ones
        adds: dict[int, tuple[Block, list[int], list[NDArray[np.float64]]]] = {}
        sets: dict[int, tuple[Block, list[int], list[NDArray[np.float64]]]] = {}
        for key, values in self.signals.items():
            ref = VariableRef.parse(key)
            v = var(ref)
            if v.causality != "input":
                raise MasterError(f"signal {key}: {ref.name} is not an input of {ref.instance}")
            if ref.name in in_b[ref.instance]:
                block = in_b[ref.instance][ref.name]
                entry = adds.setdefault(id(block), (block, [], []))
            else:
                block = blocks(by_name[ref.instance], [v])[ref.name]
                entry = sets.setdefault(id(block), (block, [], []))
            entry[1].append(block.index[ref.name])
            entry[2].append(values)
        self._signal_adds = [(b.view, np.array(i, dtype=np.intp), np.array(t)) for b, i, t in adds.values()]
        self._signal_sets = [(b.view, np.array(i, dtype=np.intp), np.array(t), b.set) for b, i, t in sets.values()]

        self._events: dict[int, list[tuple[FmuInstance, VariableInfo, Value]]] = {}
        for ev in sc.events:
            inst = by_name[ev.variable.instance]
            value = fmu_value(maps[inst.name], ev.variable.name, ev.value)
            self._events.setdefault(ev.step, []).append((inst, var(ev.variable), value))

    def _native_loop(self, instances: list[FmuInstance], row: NDArray[np.float64]) -> NativeLoop | None:
        """The C loop (:mod:`orchestrator.native_loop`) where this run allows it, else ``None``."""
        if not self.native or self._xroutes or self._xgathers or self._signal_adds or self._signal_sets:
            return None
        for inst in instances:
            if inst.fmi3 or getattr(inst.fmu, "fmiCallLogger", None) is not None:
                return None
            if any(b.suffix != "Real" for b in inst.out_blocks + inst.in_blocks + inst.post_blocks):
                return None
        lib = library()
        if lib is None:
            return None
        return NativeLoop(lib, [(i, b) for i in instances for b in i.out_blocks], self._routes,
                          [(i, b) for i in instances for b in i.in_blocks],
                          [(i, b) for i in instances for b in i.post_blocks], self._gathers, row, instances,
                          chunk=200, timing=self.timing)

    def _native_timings(self, native: NativeLoop, instances: list[FmuInstance], n_steps: int) -> None:
        """The doStep times the C loop measured, as the Python loop's timers add them up."""
        assert native.step_seconds is not None and native.samples is not None
        for j, inst in enumerate(instances):
            key = f"doStep.{inst.name}"
            self.timings[key] = self.timings.get(key, 0.0) + float(native.step_seconds[j])
            if self.step_samples is not None:
                self.step_samples.setdefault(inst.name, []).extend(native.samples[:n_steps, j].tolist())

    def _loop(self, instances: list[FmuInstance], recorder: Recorder) -> None:
        from fmpy.fmi1 import FMICallException

        sc = self.scenario
        h, K = sc.step_size, sc.n_steps
        routes, gathers, events = self._routes, self._gathers, self._events
        xroutes, xgathers = self._xroutes, self._xgathers  # mapped: empty for our own FMUs
        signal_adds, signal_sets = self._signal_adds, self._signal_sets
        readers = [(i, [b.get for b in i.out_blocks]) for i in instances if i.out_blocks]
        writers = [(i, [b.set for b in i.in_blocks]) for i in instances if i.in_blocks]
        post = [(i, [b.get for b in i.post_blocks]) for i in instances if i.post_blocks]
        steppers = [(i, i.do_step) for i in instances]
        if self.timing:
            samples = self.step_samples
            steppers = [(i, _timed(i.do_step, self.timings, f"doStep.{i.name}",
                                   None if samples is None else samples.setdefault(i.name, [])))
                        for i in instances]
            loop_start = _time.perf_counter()
        row = np.zeros(len(sc.record))
        progress = self.progress
        if progress is not None:
            progress(0, K)
        cur = instances[0]
        t = 0.0
        phase = "reading outputs"
        # Ctrl-C or SIGTERM: an exception raised inside an FMU's Python code would become
        # fmi2Fatal (PythonFMU turns every exception into it), so the signal only sets a flag,
        # checked between steps; the run then ends as Interrupted with the results so far.
        interrupted: list[int] = []
        old_handlers: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                old_handlers[signum] = signal.signal(
                    signum, lambda signum, frame: interrupted.append(signum))
        native = self._native_loop(instances, row)
        event_steps = sorted(events)
        try:
            k = 0
            while k <= K:
                if interrupted:
                    raise Interrupted(interrupted[0])
                t = k * h
                if native is not None and k < K and k not in events:
                    # the steps up to the next event (at most a chunk) in C: the same calls
                    nxt = next((e for e in event_steps if e > k), K)
                    k_end = min(nxt, K, k + native.chunk)
                    phase = "in the compiled loop"
                    n_rows, failed, status, k_at = native.run(k, k_end, h)
                    for j in range(n_rows):
                        recorder.record(float(native.times[j]), native.rows[j])
                    if n_rows:
                        self._last_time = float(native.times[n_rows - 1])
                    if self.timing:
                        self._native_timings(native, instances, n_rows if failed is None else k_at - k)
                    if failed is not None:
                        cur, phase, t = native.instances[failed], native.phases[failed], k_at * h
                        self._steps_done = k_at
                        raise FMICallException(function=native.functions[failed], status=status)
                    k = k_end
                    self._steps_done = k
                    if progress is not None:
                        progress(k, K)
                    continue
                phase = "reading outputs"
                for cur, calls in readers:  # noqa: B007 - cur names the instance of a failing call (except below)
                    for call in calls:
                        call()
                for dst, di, src, si in routes:
                    dst[di] = src[si]
                for dst, di, src, si, a, b in xroutes:
                    dst[di] = src[si] * a + b
                for dst, di, table in signal_adds:
                    dst[di] += table[:, k]
                phase = "setting inputs"
                for cur, calls in writers:  # noqa: B007 - cur names the instance of a failing call (except below)
                    for call in calls:
                        call()
                due = events.get(k)
                if due:
                    phase = "applying an event"
                    for cur, v, value in due:
                        log.info("t = %.9g s: event %s.%s = %r", t, cur.name, v.name, value)
                        cur.set_value(v, value)
                for dst, di, table, setter in signal_sets:
                    dst[di] = table[:, k]
                    setter()
                phase = "reading recorded variables"
                for cur, calls in post:  # noqa: B007 - cur names the instance of a failing call (except below)
                    for call in calls:
                        call()
                for view, bi, ci in gathers:
                    row[ci] = view[bi]
                for view, bi, ci, a, b in xgathers:
                    row[ci] = view[bi] * a + b
                recorder.record(t, row)
                self._last_time = t
                if k == K:
                    break
                phase = "in doStep"
                for cur, step in steppers:  # noqa: B007 - cur names the instance of a failing call (except below)
                    step(t, h)
                self._steps_done = k + 1
                if progress is not None:
                    progress(k + 1, K)
                k += 1
        except FMICallException as exc:
            raise call_error(cur, exc, f"{phase} at t = {t:.9g} s", t) from None
        finally:
            for signum, handler in old_handlers.items():
                signal.signal(signum, handler)
            if self.timing:
                self.timings["loop"] = _time.perf_counter() - loop_start
        if self._steps_done != K or self._last_time != K * h:
            raise MasterError(f"scenario {sc.name} stopped at t = {self._last_time!r} s before "
                              f"its stop time {K * h!r} s")


def _timed(call: Callable[[float, float], None], acc: dict[str, float], key: str,
           samples: list[float] | None = None) -> Callable[[float, float], None]:
    """``call`` with its run time accumulated in ``acc[key]`` (and appended to ``samples``)."""
    acc.setdefault(key, 0.0)
    clock = _time.perf_counter

    def wrapped(t: float, h: float) -> None:
        t0 = clock()
        try:
            call(t, h)
        finally:
            dt = clock() - t0
            acc[key] += dt
            if samples is not None:
                samples.append(dt)
    return wrapped


def run_scenario(scenario: Scenario, out_dir: Path | str | None = None, *,
                 progress: ProgressCallback | None = None, flush_every: int = 1,
                 folder: Path | str | None = None, checks: Sequence[PreRunCheck] = ()) -> RunResult:
    """Run ``scenario``; shorthand for ``Master(scenario, out_dir, ...).run()``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : Path or str, optional
        Writes ``<out_dir>/<name>/<name>.csv`` and ``.mat``; ``None``: in memory only.
    progress : ProgressCallback, optional
    flush_every : int
        CSV flush interval in rows.
    folder : Path or str, optional
        Write into this folder as it is, no staging (see :class:`Master`).
    checks : sequence of PreRunCheck
        Pre-run checks (see :class:`Master`).

    Returns
    -------
    RunResult

    Raises
    ------
    ScenarioError, FmuCallError, MasterError
        See :meth:`Master.run`.
    """
    return Master(scenario, out_dir, progress=progress, flush_every=flush_every, folder=folder,
                  checks=checks).run()
