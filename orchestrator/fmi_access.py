"""Calling an FMU through FMI 2.0 or 3.0: instances, batched value access, log messages.

:class:`FmuInstance` wraps one FMPy ``FMU2Slave``/``FMU3Slave`` with its life cycle
(instantiate, initialize, step, terminate and free); :class:`Block` moves all values of one
FMI type of one instance in one ``get``/``set`` call through a reusable ctypes buffer, with
a numpy view for the master's vectorized copies.  FMU log messages go to the :mod:`logging`
logger ``orchestrator.fmu.<instance>`` (:class:`LogSink`); :func:`call_error` turns a failed
FMI call into a :class:`~orchestrator.errors.FmuCallError` naming the instance, the time and
the FMU's last logged error.
"""
from __future__ import annotations

import ctypes
import logging
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import FmuCallError, MasterError
from .fmu_interface import FmuInterface, Value, VariableInfo
from .pythonfmu_quirks import add_slave_module_reference, keep_after_fatal, logged_initialization_error

__all__ = ["STATUS_NAMES", "LogSink", "expand_fmi_log", "Block", "blocks", "FmuInstance", "fmi2_callbacks",
           "call_error"]

log = logging.getLogger("orchestrator.master")

#: FMI status names by value (FMI 2.0 and 3.0 agree on ok ... fatal).
STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)


# ----------------------------------------------------------------------------- FMU logging
_REFERENCE = re.compile(r"##|#([ribs])(\d+)#")


def expand_fmi_log(message: str, names: Mapping[tuple[str, int], str] | None = None) -> str:
    """A log message as the FMI Library shows it (FMI 2.0 section 2.1.5): ``##`` is ``#`` and
    ``#<t><vr>#`` (``t`` one of ``r, i, b, s``: Real, Integer, Boolean, String) is the name of
    the variable of that type with value reference ``vr`` (``names[(t, vr)]``); a reference
    without a name, and any other ``#``, stay as they are."""
    known = names or {}

    def one(m: re.Match[str]) -> str:
        if m.group(0) == "##":
            return "#"
        return known.get((m.group(1), int(m.group(2))), m.group(0))

    return _REFERENCE.sub(one, message)


class LogSink:
    """Receives the log messages of one instance: forwards to logging, keeps the last error.

    A message of status error or fatal is logged at debug level (``-v``) when it arrives and
    kept: the call it belongs to fails, and the master's one error line
    (:func:`call_error`) carries its text, so it is printed once.  Messages that no failing
    call reported (an FMU that logs an error and returns ``fmi2OK``, as PythonFMU's binary
    does) are logged at error level when the instance is freed (:meth:`flush_unreported`).
    """

    def __init__(self, instance: str) -> None:
        self.logger = logging.getLogger(f"orchestrator.fmu.{instance}")
        self.last_error: str | None = None
        self.last_message: str | None = None
        self.unreported: list[tuple[int, str]] = []

    def __call__(self, status: int, category: str, message: str) -> None:
        message = expand_fmi_log(message)
        self.last_message = message
        if status >= 2:
            self.last_error = message
        level = _LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR
        if level >= logging.ERROR:
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
            self.unreported.append((level, f"[{label}{'/' + category if category else ''}] {message}"))
            level = logging.DEBUG
        if self.logger.isEnabledFor(level):
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
            prefix = f"[{label}{'/' + category if category else ''}] "
            # a Python traceback the FMU appends to its message: only at debug level (-v)
            head, sep, trace = message.partition("\nTraceback (most recent call last):")
            if sep and not self.logger.isEnabledFor(logging.DEBUG):
                self.logger.log(level, "%s%s (traceback with -v)", prefix, head.rstrip())
            else:
                self.logger.log(level, "%s%s", prefix, message)

    def error_text(self) -> str | None:
        """The last error message (else the last message), or None; the messages so far
        count as reported (the caller puts them into its error)."""
        self.unreported.clear()
        return self.last_error or self.last_message

    def flush_unreported(self) -> None:
        """Log the error messages that no failed call reported, at their level."""
        for level, text in self.unreported:
            head, sep, _ = text.partition("\nTraceback (most recent call last):")
            self.logger.log(level, "%s%s", head.rstrip(), " (traceback with -v)" if sep else "")
        self.unreported.clear()


def _decode(raw: bytes | None) -> str:
    return raw.decode("utf-8", "replace") if raw else ""


#: FMI 2.0 instance name (bytes) -> sink.  fmpy's native logger proxy (needed because the
#: FMI 2.0 logger is variadic) forwards to ONE process-wide Python callback, so a single,
#: never-freed callback dispatches on the instance name.
_FMI2_SINKS: dict[bytes, LogSink] = {}
_FALLBACK_SINK = LogSink("_unknown")


def _fmi2_logger(env: Any, instance_name: bytes | None, status: int, category: bytes | None,
                 message: bytes | None) -> None:
    try:
        sink = _FMI2_SINKS.get(instance_name or b"", _FALLBACK_SINK)
        sink(int(status), _decode(category), _decode(message))
    except Exception:  # noqa: BLE001 - never raise into C
        pass


_FMI2_LOGGER_CB: Any = None


def fmi2_callbacks() -> Any:
    """A fresh callbacks struct whose logger goes (through fmpy's proxy) to our dispatcher."""
    global _FMI2_LOGGER_CB
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if _FMI2_LOGGER_CB is None:
        _FMI2_LOGGER_CB = fmi2CallbackLoggerTYPE(_fmi2_logger)  # module lifetime
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER_CB
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))  # (re)points the proxy's target at our dispatcher
    return cb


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


class Block:
    """Value references of one FMI type of one instance, with a reusable ctypes buffer.

    ``get()`` / ``set()`` move all values in one FMI call; ``view`` is a numpy view of the
    buffer (so connections and recording are vectorized copies).
    """

    def __init__(self, inst: "FmuInstance", suffix: str, ctype: Any,
                 variables: Sequence[VariableInfo]) -> None:
        n = len(variables)
        #: the FMI type of the block's functions (``Real``, ``Integer``, ..., FMI 3.0's ``Float64``, ...)
        self.suffix = suffix
        self.n = n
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
        #: the value references and the buffer the FMI calls take (also the master's C loop)
        self.vrs, self.buf = vrs, buf


def blocks(inst: "FmuInstance", variables: Sequence[VariableInfo]) -> dict[str, Block]:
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
    out: dict[str, Block] = {}
    for suffix, vs in groups.items():
        block = Block(inst, suffix, ctypes_of[suffix], vs)
        for v in vs:
            out[v.name] = block
    return out


class FmuInstance:
    """One instantiated FMU: FMPy object, interface, log sink, I/O blocks."""

    def __init__(self, name: str, iface: FmuInterface, unzipdir: Path) -> None:
        self.name = name
        self.iface = iface
        self.fmi3 = iface.fmi_version.startswith("3")
        self.sink = LogSink(name)
        self.unzipdir = unzipdir
        self.fmu: Any = None
        self.instantiated = False
        self.initialized = False
        self.fatal = False  # an FMI call returned fmi2Fatal (or instantiation failed)
        self.out_blocks: list[Block] = []   # read before connections/events
        self.in_blocks: list[Block] = []    # written with the connected inputs
        self.post_blocks: list[Block] = []  # recorded non-outputs, read after the sets
        self._fmi3_cb: Any = None

    def label(self) -> str:
        return f"instance {self.name} ({self.iface.model_name})"

    # -- life cycle
    def instantiate(self, fmi2_callbacks: Any) -> None:
        iface = self.iface
        add_slave_module_reference(self.unzipdir, iface)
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
        """Leave initialization mode; an error the FMU logged meanwhile is a failure
        (:func:`~orchestrator.pythonfmu_quirks.logged_initialization_error`)."""
        self.sink.last_error = None
        self.fmu.exitInitializationMode()
        self.initialized = True
        error = logged_initialization_error(self.label(), self.name, self.sink.last_error)
        if error is not None:
            self.sink.unreported.clear()          # the error carries the message
            raise error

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

        After ``fatal`` no ``terminate`` (FMI forbids it); a PythonFMU instance is then not
        freed at all (:func:`~orchestrator.pythonfmu_quirks.keep_after_fatal`).
        """
        self.sink.flush_unreported()
        if self.fmu is None or not self.instantiated:
            return
        self.instantiated = False
        if keep_after_fatal(self.iface, self.fatal, self.fmu, self.sink, self._fmi3_cb):
            log.debug("%s: not freed after fmi2Fatal (PythonFMU 0.7 double release)", self.label())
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


def call_error(inst: FmuInstance, exc: Exception, when: str, t: float | None) -> FmuCallError:
    """The :class:`~orchestrator.errors.FmuCallError` of a failed call (or instantiation) of
    ``inst``; marks the instance ``fatal`` where the FMI standard forbids further calls."""
    from fmpy.fmi1 import FMICallException

    if isinstance(exc, FMICallException):
        function, status = exc.function, int(exc.status)
        if status >= 4:
            inst.fatal = True
        what = f"{function} returned {STATUS_NAMES[status] if 0 <= status < 6 else status}"
    else:
        function, status = ("fmi3Instantiate" if inst.fmi3 else "fmi2Instantiate"), None
        inst.fatal = True
        what = f"{function} failed ({exc})"
    full = inst.sink.error_text()
    first = full.strip().splitlines()[0] if full and full.strip() else "no message logged by the FMU"
    return FmuCallError(f"{inst.label()} failed {when}: {what}: {first}",
                        instance=inst.name, function=function, status=status, time=t,
                        fmu_message=full)
