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
3. apply the events due at step ``k`` (tunable parameters and unconnected inputs);
4. record the row ``t_k``: outputs as read in 1., recorded non-outputs (inputs, parameters,
   locals) read after 2.-3., i.e. the values in effect over ``[t_k, t_k + h)``;
5. if ``k < K``: ``doStep(t_k, h)`` on every instance, in scenario order.

So every input sees the outputs of the previous communication point (Jacobi), as the
timing contract of docs/design.md section 7 needs.  The run ends at ``t_K = K * h`` exactly,
after recording it.  Any FMI call returning a status worse than ``warning`` raises
:class:`~orchestrator.errors.FmuCallError` naming the instance, the time and the FMU's last
logged error; every instance is terminated and freed in ``finally``, and the recorder closed
(CSV complete up to the last good point, ``.mat`` written).

Before anything is instantiated the scenario is re-checked against the FMUs
(:func:`~orchestrator.scenario.check_compatibility`: step grid, ``Ta`` divisibility,
``model_sha256`` fingerprints).  Each FMU file is extracted once into a temporary folder
that is removed at the end.  FMU log messages go to the :mod:`logging` logger
``orchestrator.fmu.<instance>``.
"""
from __future__ import annotations

import ctypes
import importlib
import logging
import shutil
import signal
import sys
import threading
import tempfile
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .clearance import clearance_warnings
from .errors import FmuCallError, Interrupted, MasterError
from .mapping import connection_transform, fmu_value, mapped_interface
from .provenance import column_units, write_run_files
from .recorder import Recorder
from .results import ResultStage
from .scenario import (FmuInterface, Scenario, Value, VariableInfo, VariableRef,
                       check_compatibility, read_interface)

__all__ = ["ProgressCallback", "RunResult", "Master", "run_scenario", "result_paths"]

log = logging.getLogger(__name__)

#: ``progress(k, K)``: called with ``k = 0`` before the first step and after every step.
ProgressCallback = Callable[[int, int], None]

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)


@dataclass
class RunResult:
    """Outcome of a run (also attached as ``MasterError.result`` when a run fails).

    Attributes
    ----------
    scenario : str
        Scenario name.
    reached_time : float
        Time of the last recorded communication point (``n_steps * h`` when complete;
        NaN if the run failed before recording ``t = 0``).
    n_steps : int
        Communication steps completed (``doStep`` done on every instance).
    csv_path, mat_path : Path or None
        Result files (``None`` for an in-memory run).
    wall_time : float
        Wall-clock duration of the run [s], set-up and clean-up included.
    data : dict[str, numpy.ndarray]
        The recorded columns (``time`` and ``instance.variable``), one value per point.
    completed : bool
        True if the run reached its stop time.
    provenance_path : Path or None
        ``<name>.provenance.json`` next to the CSV (:mod:`orchestrator.provenance`; with it
        ``<name>.scenario.toml`` and ``<name>.units.csv``); ``None`` for an in-memory run.
    """

    scenario: str
    reached_time: float
    n_steps: int
    csv_path: Path | None
    mat_path: Path | None
    wall_time: float
    data: dict[str, NDArray[np.float64]] = field(repr=False)
    completed: bool = True
    provenance_path: Path | None = None


def result_paths(out_dir: Path | str, scenario_name: str) -> tuple[Path, Path]:
    """``(<out>/<name>/<name>.csv, <out>/<name>/<name>.mat)``."""
    folder = Path(out_dir) / scenario_name
    return folder / f"{scenario_name}.csv", folder / f"{scenario_name}.mat"


# ----------------------------------------------------------------------------- FMU logging
class _LogSink:
    """Receives the log messages of one instance: forwards to logging, keeps the last error."""

    def __init__(self, instance: str) -> None:
        self.logger = logging.getLogger(f"orchestrator.fmu.{instance}")
        self.last_error: str | None = None
        self.last_message: str | None = None

    def __call__(self, status: int, category: str, message: str) -> None:
        self.last_message = message
        if status >= 2:
            self.last_error = message
        level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
        if self.logger.isEnabledFor(level):
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            prefix = f"[{label}{'/' + category if category else ''}] "
            # a Python traceback the FMU appends to its message: only at debug level (-v)
            head, sep, trace = message.partition("\nTraceback (most recent call last):")
            if sep and not self.logger.isEnabledFor(logging.DEBUG):
                self.logger.log(level, "%s%s (traceback with -v)", prefix, head.rstrip())
            else:
                self.logger.log(level, "%s%s", prefix, message)

    def error_text(self) -> str | None:
        """The last error message (else the last message), or None."""
        return self.last_error or self.last_message


def _decode(raw: bytes | None) -> str:
    return raw.decode("utf-8", "replace") if raw else ""


#: FMI 2.0 instance name (bytes) -> sink.  fmpy's native logger proxy (needed because the
#: FMI 2.0 logger is variadic) forwards to ONE process-wide Python callback, so a single,
#: never-freed callback dispatches on the instance name.
_FMI2_SINKS: dict[bytes, _LogSink] = {}
_FALLBACK_SINK = _LogSink("_unknown")


def _fmi2_logger(env: Any, instance_name: bytes | None, status: int, category: bytes | None,
                 message: bytes | None) -> None:
    try:
        sink = _FMI2_SINKS.get(instance_name or b"", _FALLBACK_SINK)
        sink(int(status), _decode(category), _decode(message))
    except Exception:  # noqa: BLE001 - never raise into C
        pass


_FMI2_LOGGER_CB: Any = None


def _fmi2_callbacks() -> Any:
    """A fresh callbacks struct whose logger goes (through fmpy's proxy) to our dispatcher."""
    global _FMI2_LOGGER_CB
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    if _FMI2_LOGGER_CB is None:
        _FMI2_LOGGER_CB = fmi2CallbackLoggerTYPE(_fmi2_logger)  # module lifetime
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER_CB
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))  # (re)points the proxy's target at our dispatcher
    return cb


# ----------------------------------------------------------------------------- PythonFMU quirk
def _share_installed_packages(resources: Path) -> None:
    """Import installed copies of the Python packages an FMU bundles, where byte-identical.

    PythonFMU imports an FMU's packages from its extracted ``resources`` folder, a new
    temporary folder per run that this master deletes after the run.  A bundled package whose
    ``*.py`` files are identical to those of an importable installed package of the same name
    is imported from the installation instead (the shared interpreter then uses it for the
    FMU, exactly the same code).  Anything else (a differing or missing installed package) is
    left to the FMU.

    The compiled kernels no longer depend on this: they are found by content, in the cache the
    FMU ships or the per-user cache (:mod:`maglev_shaft._jit`), wherever the modules were
    imported from, and the results are the same either way.  It stays because a process that
    runs several scenarios (``orchestrate paper``, sweeps) then keeps modules whose source
    files exist after each run's folder is deleted (tracebacks and ``inspect`` show them).
    """
    import importlib.util

    for pkg_dir in sorted(resources.glob("maglev_*")):
        name = pkg_dir.name
        if name in sys.modules or not (pkg_dir / "__init__.py").is_file():
            continue
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.submodule_search_locations:
            continue
        installed = Path(list(spec.submodule_search_locations)[0])
        if installed.resolve() == pkg_dir.resolve():
            continue
        bundled = {f.name: f.read_bytes() for f in pkg_dir.glob("*.py")}
        mine = {f.name: f.read_bytes() for f in installed.glob("*.py")}
        if bundled == mine:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 - the FMU then imports its own copy
                log.debug("import of installed %s failed", name, exc_info=True)


def _pythonfmu_refcount_fix(unzipdir: Path, iface: FmuInterface) -> None:
    """Compensate a reference-count bug of PythonFMU 0.7 before instantiating its FMUs.

    PythonFMU 0.7's ``fmi2Instantiate`` (``findClass``) calls ``Py_DECREF`` on the slave
    module's ``__dict__``, a borrowed reference, once per instantiation.  In a Python host
    the module stays in ``sys.modules`` (shared interpreter), so the second instance of an
    FMU in a process finds a freed module (``module has no attribute ...``) or crashes.
    We import the slave module (as PythonFMU is about to) and add the missing reference.
    If a later PythonFMU fixes the bug, this only leaks one reference to a module dict.
    """
    if not iface.generation_tool.lower().startswith("pythonfmu"):
        return
    resources = unzipdir / "resources"
    marker = resources / "slavemodule.txt"
    if not marker.is_file():
        return
    name = marker.read_text(encoding="utf-8").strip().splitlines()[0].strip()
    module = sys.modules.get(name)
    if module is None:
        _share_installed_packages(resources)
        entry = str(resources)
        sys.path.insert(0, entry)
        try:
            module = importlib.import_module(name)
        except Exception:  # noqa: BLE001 - let the FMU report its own import error
            log.debug("pre-import of PythonFMU slave module %s failed", name, exc_info=True)
            return
        finally:
            if entry in sys.path:
                sys.path.remove(entry)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


#: Instances that must never be freed (see :meth:`_Instance.free`); kept alive here.
_LEAKED: list[Any] = []


# ----------------------------------------------------------------------------- FMI access
_FMI2_ACCESS = {  # type -> (function suffix, ctypes type)
    "Real": ("Real", ctypes.c_double),
    "Integer": ("Integer", ctypes.c_int),
    "Enumeration": ("Integer", ctypes.c_int),
    "Boolean": ("Boolean", ctypes.c_int),
}
_FMI3_ACCESS = {
    "Float64": ("Float64", ctypes.c_double), "Float32": ("Float32", ctypes.c_float),
    "Int8": ("Int8", ctypes.c_int8), "UInt8": ("UInt8", ctypes.c_uint8),
    "Int16": ("Int16", ctypes.c_int16), "UInt16": ("UInt16", ctypes.c_uint16),
    "Int32": ("Int32", ctypes.c_int32), "UInt32": ("UInt32", ctypes.c_uint32),
    "Int64": ("Int64", ctypes.c_int64), "UInt64": ("UInt64", ctypes.c_uint64),
    "Enumeration": ("Int64", ctypes.c_int64), "Boolean": ("Boolean", ctypes.c_bool),
}
_FMI2_SETTER = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                "Boolean": "setBoolean", "String": "setString"}


class _Block:
    """Value references of one FMI type of one instance, with a reusable ctypes buffer.

    ``get()`` / ``set()`` move all values in one FMI call; ``view`` is a numpy view of the
    buffer (so connections and recording are vectorized copies).
    """

    def __init__(self, inst: "_Instance", suffix: str, ctype: Any,
                 variables: Sequence[VariableInfo]) -> None:
        n = len(variables)
        self.names = [v.name for v in variables]
        self.index = {v.name: i for i, v in enumerate(variables)}
        vrs = (ctypes.c_uint * n)(*[v.value_reference for v in variables])
        buf = (ctype * n)()
        self.view: NDArray[Any] = np.ctypeslib.as_array(buf)
        fmu, comp = inst.fmu, inst.fmu.component
        if inst.fmi3:
            fget, fset = getattr(fmu, f"fmi3Get{suffix}"), getattr(fmu, f"fmi3Set{suffix}")
            self.get: Callable[[], Any] = lambda: fget(comp, vrs, n, buf, n)
            self.set: Callable[[], Any] = lambda: fset(comp, vrs, n, buf, n)
        else:
            fget, fset = getattr(fmu, f"fmi2Get{suffix}"), getattr(fmu, f"fmi2Set{suffix}")
            self.get = lambda: fget(comp, vrs, n, buf)
            self.set = lambda: fset(comp, vrs, n, buf)
        self._keep = (vrs, buf)


def _blocks(inst: "_Instance", variables: Sequence[VariableInfo]) -> dict[str, _Block]:
    """Group variables by FMI access type; ``{variable name: block}``."""
    table = _FMI3_ACCESS if inst.fmi3 else _FMI2_ACCESS
    groups: dict[str, list[VariableInfo]] = {}
    ctypes_of: dict[str, Any] = {}
    for v in variables:
        if v.type not in table:
            raise MasterError(f"{inst.name}.{v.name}: type {v.type} cannot be connected or "
                              "recorded by this master")
        suffix, ctype = table[v.type]
        groups.setdefault(suffix, []).append(v)
        ctypes_of[suffix] = ctype
    out: dict[str, _Block] = {}
    for suffix, vs in groups.items():
        block = _Block(inst, suffix, ctypes_of[suffix], vs)
        for v in vs:
            out[v.name] = block
    return out


class _Instance:
    """One instantiated FMU: FMPy object, interface, log sink, I/O blocks."""

    def __init__(self, name: str, iface: FmuInterface, unzipdir: Path) -> None:
        self.name = name
        self.iface = iface
        self.fmi3 = iface.fmi_version.startswith("3")
        self.sink = _LogSink(name)
        self.unzipdir = unzipdir
        self.fmu: Any = None
        self.instantiated = False
        self.initialized = False
        self.fatal = False  # an FMI call returned fmi2Fatal (or instantiation failed)
        self.out_blocks: list[_Block] = []   # read before connections/events
        self.in_blocks: list[_Block] = []    # written with the connected inputs
        self.post_blocks: list[_Block] = []  # recorded non-outputs, read after the sets
        self._fmi3_cb: Any = None

    def label(self) -> str:
        return f"instance {self.name} ({self.iface.model_name})"

    # -- life cycle
    def instantiate(self, fmi2_callbacks: Any) -> None:
        iface = self.iface
        _pythonfmu_refcount_fix(self.unzipdir, iface)
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=iface.guid, unzipDirectory=str(self.unzipdir),
                                 modelIdentifier=iface.model_identifier, instanceName=self.name)
            sink = self.sink

            def log3(env: Any, status: int, category: bytes | None, message: bytes | None) -> None:
                try:
                    sink(int(status), _decode(category), _decode(message))
                except Exception:  # noqa: BLE001
                    pass

            self._fmi3_cb = log3
            self.fmu.instantiate(loggingOn=True, logMessage=log3)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(guid=iface.guid, unzipDirectory=str(self.unzipdir),
                                 modelIdentifier=iface.model_identifier, instanceName=self.name)
            _FMI2_SINKS[self.name.encode("utf-8")] = self.sink
            self.fmu.instantiate(callbacks=fmi2_callbacks, loggingOn=True)
        self.instantiated = True

    def enter_initialization(self, stop_time: float) -> None:
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        else:
            self.fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
            self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()
        self.initialized = True

    def set_value(self, var: VariableInfo, value: Value) -> None:
        """Set one variable of any supported type (parameters, events; not the hot path)."""
        vr = [var.value_reference]
        if self.fmi3:
            method = {"Enumeration": "setInt64"}.get(var.type, f"set{var.type}")
        else:
            method = _FMI2_SETTER.get(var.type, "")
        setter = getattr(self.fmu, method, None)
        if setter is None:
            raise MasterError(f"{self.name}.{var.name}: cannot set a {var.type} variable")
        setter(vr, [value])

    def do_step(self, t: float, h: float) -> None:
        if self.fmi3:
            _event, terminate, _early, _last = self.fmu.doStep(t, h)
            if terminate:
                raise MasterError(f"{self.label()} requested to terminate the simulation at "
                                  f"t = {t:.9g} s: {self.sink.error_text() or 'no message'}")
        else:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)

    def free(self) -> None:
        """Terminate and free; problems are logged, not raised.

        After ``fatal`` no ``terminate`` (FMI forbids it).  A PythonFMU 0.7 instance that
        returned ``fmi2Fatal`` (a Python exception) is not freed either: its
        ``fmi2FreeInstance`` then releases the slave class, instance and log list a second
        time and corrupts the host interpreter (a later segmentation fault).  It is leaked
        (kept in :data:`_LEAKED`), which is harmless for a failed run.
        """
        if self.fmu is None or not self.instantiated:
            return
        self.instantiated = False
        if self.fatal and self.iface.generation_tool.lower().startswith("pythonfmu"):
            log.debug("%s: not freed after fmi2Fatal (PythonFMU 0.7 double release)", self.label())
            _LEAKED.append((self.fmu, self.sink, self._fmi3_cb))
            return
        if self.initialized and not self.fatal:
            try:
                self.fmu.terminate()
            except Exception as exc:  # noqa: BLE001
                log.warning("%s: terminate failed: %s", self.label(), exc)
        try:
            self.fmu.freeInstance()
        except Exception as exc:  # noqa: BLE001
            log.warning("%s: freeInstance failed: %s", self.label(), exc)
        finally:
            if _FMI2_SINKS.get(self.name.encode("utf-8")) is self.sink:
                del _FMI2_SINKS[self.name.encode("utf-8")]


# ----------------------------------------------------------------------------- the master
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
        :func:`orchestrator.report.run_into`); instead of ``out_dir``.

    With ``out_dir`` the files are written into a temporary folder next to
    ``<out_dir>/<name>`` and moved there when the run is complete
    (:class:`orchestrator.results.ResultStage`); a failed or interrupted run leaves the previous
    results as they were and its own, if it recorded any row, in ``<out_dir>/<name>.incomplete``.
    """

    def __init__(self, scenario: Scenario, out_dir: Path | str | None = None, *,
                 progress: ProgressCallback | None = None, flush_every: int = 1,
                 timing: bool = False, step_samples: bool = False,
                 folder: Path | str | None = None) -> None:
        self.scenario = scenario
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
        for warning in clearance_warnings(sc, interfaces):   # a touchdown ahead, not an error
            log.warning("%s", warning)
        log.info("scenario %s: %d instance(s), %d steps of %g s to t = %g s", sc.name,
                 len(sc.instances), sc.n_steps, sc.step_size, sc.final_time)

        csv_path, mat_path = self.csv_path, self.mat_path
        stage = None
        if self._stage_dest is not None and csv_path is not None and mat_path is not None:
            stage = ResultStage(self._stage_dest, csv_path.name)
            csv_path, mat_path = stage.path / csv_path.name, stage.path / mat_path.name
        tmp = Path(tempfile.mkdtemp(prefix="orchestrate-"))
        instances: list[_Instance] = []
        recorder: Recorder | None = None
        failure: BaseException | None = None
        self._steps_done = 0
        self._last_time = float("nan")
        try:
            unzipped: dict[Path, Path] = {}
            from fmpy import extract

            for i, spec in enumerate(sc.instances):
                if spec.fmu not in unzipped:
                    target = tmp / f"{len(unzipped)}_{spec.fmu.stem}"
                    unzipped[spec.fmu] = Path(extract(str(spec.fmu), unzipdir=str(target)))
                instances.append(_Instance(spec.name, interfaces[spec.name], unzipped[spec.fmu]))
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
            _cleanup_sys_path([inst.unzipdir for inst in instances])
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
    def _call_error(self, inst: _Instance, exc: Exception, when: str,
                    t: float | None) -> FmuCallError:
        from fmpy.fmi1 import FMICallException

        if isinstance(exc, FMICallException):
            function, status = exc.function, int(exc.status)
            if status >= 4:
                inst.fatal = True
            what = f"{function} returned {_STATUS[status] if 0 <= status < 6 else status}"
        else:
            function, status = ("fmi3Instantiate" if inst.fmi3 else "fmi2Instantiate"), None
            inst.fatal = True
            what = f"{function} failed ({exc})"
        full = inst.sink.error_text()
        first = full.strip().splitlines()[0] if full and full.strip() else "no message logged by the FMU"
        return FmuCallError(f"{inst.label()} failed {when}: {what}: {first}",
                            instance=inst.name, function=function, status=status, time=t,
                            fmu_message=full)

    def _initialize(self, instances: list[_Instance]) -> None:
        sc = self.scenario
        cb = None if all(i.fmi3 for i in instances) else _fmi2_callbacks()
        self._callbacks = cb  # must outlive the instances
        for inst, spec in zip(instances, sc.instances):
            try:
                inst.instantiate(cb)
                inst.enter_initialization(sc.final_time)
                for pname, value in spec.parameters.items():
                    inst.set_value(inst.iface.variables[pname], fmu_value(spec.mapping, pname, value))
                inst.sink.last_error = None
                inst.exit_initialization()
                if inst.sink.last_error is not None:
                    # PythonFMU 0.7 slaves cannot return an error status from
                    # fmi2ExitInitializationMode without corrupting the host (maglev_fmi):
                    # they log the error and refuse every step; fail here, before stepping.
                    full = inst.sink.last_error
                    raise FmuCallError(
                        f"{inst.label()} failed during initialization: fmi2ExitInitializationMode "
                        f"logged an error: {full.strip().splitlines()[0]}",
                        instance=inst.name, function="fmi2ExitInitializationMode", status=None,
                        time=None, fmu_message=full)
            except MasterError:
                raise
            except Exception as exc:  # noqa: BLE001
                raise self._call_error(inst, exc, "during initialization", None) from None
        self._wire(instances)

    def _wire(self, instances: list[_Instance]) -> None:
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
        out_b: dict[str, dict[str, _Block]] = {}
        in_b: dict[str, dict[str, _Block]] = {}
        post_b: dict[str, dict[str, _Block]] = {}
        for inst in instances:
            out_b[inst.name] = _blocks(inst, need_out[inst.name])
            in_b[inst.name] = _blocks(inst, need_in[inst.name])
            post_b[inst.name] = _blocks(inst, need_post[inst.name])
            inst.out_blocks = list(dict.fromkeys(out_b[inst.name].values()))
            inst.in_blocks = list(dict.fromkeys(in_b[inst.name].values()))
            inst.post_blocks = list(dict.fromkeys(post_b[inst.name].values()))

        # connections grouped per (target block, source block) -> one fancy-index copy each;
        # connections through a declared mapping (orchestrator.mapping) get dst = a * src + b
        maps = {spec.name: spec.mapping for spec in sc.instances}
        routes: dict[tuple[int, int, bool], tuple[_Block, _Block, list[int], list[int], list[tuple[float, float]]]] = {}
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

        gathers: dict[tuple[int, bool], tuple[_Block, list[int], list[int], list[tuple[float, float]]]] = {}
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

        self._events: dict[int, list[tuple[_Instance, VariableInfo, Value]]] = {}
        for ev in sc.events:
            inst = by_name[ev.variable.instance]
            value = fmu_value(maps[inst.name], ev.variable.name, ev.value)
            self._events.setdefault(ev.step, []).append((inst, var(ev.variable), value))

    def _loop(self, instances: list[_Instance], recorder: Recorder) -> None:
        from fmpy.fmi1 import FMICallException

        sc = self.scenario
        h, K = sc.step_size, sc.n_steps
        routes, gathers, events = self._routes, self._gathers, self._events
        xroutes, xgathers = self._xroutes, self._xgathers  # mapped: empty for our own FMUs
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
        try:
            for k in range(K + 1):
                if interrupted:
                    raise Interrupted(interrupted[0])
                t = k * h
                phase = "reading outputs"
                for cur, calls in readers:
                    for call in calls:
                        call()
                for dst, di, src, si in routes:
                    dst[di] = src[si]
                for dst, di, src, si, a, b in xroutes:
                    dst[di] = src[si] * a + b
                phase = "setting inputs"
                for cur, calls in writers:
                    for call in calls:
                        call()
                due = events.get(k)
                if due:
                    phase = "applying an event"
                    for cur, v, value in due:
                        log.info("t = %.9g s: event %s.%s = %r", t, cur.name, v.name, value)
                        cur.set_value(v, value)
                phase = "reading recorded variables"
                for cur, calls in post:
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
                for cur, step in steppers:
                    step(t, h)
                self._steps_done = k + 1
                if progress is not None:
                    progress(k + 1, K)
        except FMICallException as exc:
            raise self._call_error(cur, exc, f"{phase} at t = {t:.9g} s", t) from None
        finally:
            for signum, handler in old_handlers.items():
                signal.signal(signum, handler)
            if self.timing:
                self.timings["loop"] = _time.perf_counter() - loop_start
        if self._steps_done != K or self._last_time != K * h:
            raise MasterError(f"scenario {sc.name} stopped at t = {self._last_time!r} s before "
                              f"its stop time {K * h!r} s")


def failure_reason(exc: BaseException) -> str:
    """One line on why a run ended early, for ``INCOMPLETE.txt``."""
    if isinstance(exc, Interrupted) and exc.signum != signal.SIGINT:
        return f"interrupted ({signal.Signals(exc.signum).name})"
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (Ctrl-C)"
    if not isinstance(exc, Exception):  # SystemExit, GeneratorExit, ...
        return f"interrupted ({type(exc).__name__})"
    return f"failed: {' '.join(str(exc).split()) or type(exc).__name__}"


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


def _cleanup_sys_path(unzipdirs: Sequence[Path]) -> None:
    """Drop the ``resources`` folders PythonFMU put on ``sys.path`` (they are deleted)."""
    dead = {str(d / "resources") for d in unzipdirs}
    sys.path[:] = [p for p in sys.path if p not in dead]


def run_scenario(scenario: Scenario, out_dir: Path | str | None = None, *,
                 progress: ProgressCallback | None = None, flush_every: int = 1,
                 folder: Path | str | None = None) -> RunResult:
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

    Returns
    -------
    RunResult

    Raises
    ------
    ScenarioError, FmuCallError, MasterError
        See :meth:`Master.run`.
    """
    return Master(scenario, out_dir, progress=progress, flush_every=flush_every, folder=folder).run()
