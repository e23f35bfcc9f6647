"""FMU states of :class:`maglev_fmi.ModelSlave`: ``fmi2GetFMUstate``/``fmi2SetFMUstate`` and the
check of deserialized bytes.

An FMU state keeps the FMI state too: FMI 2.0 lets a host restore a state taken in step mode
after ``fmi2Terminate`` or an error, and the instance is then in step mode again.

A state carries the identity of its FMU (``__fmu__``, the model name; the native wrapper adds
model identifier and GUID in memory and in the serialized bytes).  Deserialized bytes come from
outside: :meth:`FmuStates._fmu_state_from_bytes` marks them, and before they are restored
:meth:`FmuStates._fmu_state_problem` checks them like ``fmi2Set*`` and the initialization check
the same values (every variable present with a value of its type and range, the constants
those of this build, the parameters accepted by the model).  A refused state changes nothing.
"""
from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any, Callable, Optional

from pythonfmu import Boolean, Fmi2Slave, Fmi2Variability, Integer, Real, String

from . import states
from .errors import FmiCallError, RestoreError, one_line
from .variables import FREE, VariableDecl, article

__all__ = ["FmuStates"]

#: keys of an FMU state besides the variables (:meth:`FmuStates._get_fmu_state`)
_STATE_KEYS = frozenset({"__internal__", "__initialized__", "__fmi_state__", "__fmu__"})
#: the key :meth:`FmuStates._fmu_state_from_bytes` adds: True for bytes not yet checked,
#: _CHECKED once :meth:`FmuStates._fmu_state_problem` accepted them
_FROM_BYTES = "__from_bytes__"
_MALFORMED = "__malformed__"
_CHECKED = "checked"
#: what a value of each kind may be in a deserialized state (JSON: bool is no number here)
_STATE_VALUE_OK: dict[type, Callable[[Any], bool]] = {
    Real: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    Integer: lambda v: isinstance(v, int) and not isinstance(v, bool) and -2**31 <= v < 2**31,
    Boolean: lambda v: isinstance(v, bool),
    String: lambda v: isinstance(v, str),
}


class FmuStates(Fmi2Slave):
    """The FMU-state methods of :class:`maglev_fmi.ModelSlave` (a mixin; see the module
    docstring)."""

    _state: str
    _initialized: bool
    _accepted_step: float
    variable_decls: dict[str, VariableDecl]

    if TYPE_CHECKING:
        def _refuse(self, message: str, error: type[FmiCallError]) -> None: ...

        def _set_state(self, state: str) -> None: ...

        def _internal_state(self) -> dict[str, Any]: ...

        def _restore_internal_state(self, state: dict[str, Any]) -> None: ...

    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        state["__internal__"] = self._internal_state()
        state["__initialized__"] = self._initialized
        state["__fmi_state__"] = self._state
        state["__fmu__"] = self.modelName
        return state

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        """PythonFMU's JSON form, marked as coming from outside (checked before it is
        restored).  Never raises (PythonFMU's own binary turns an exception into
        ``fmi2Fatal``): malformed bytes give a state that every restore refuses."""
        try:
            data = json.loads(bytes(state).decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            return {_FROM_BYTES: True, _MALFORMED: f"{type(exc).__name__}: {one_line(str(exc))}"}
        if not isinstance(data, dict):
            return {_FROM_BYTES: True, _MALFORMED: f"a JSON {type(data).__name__}, not an object"}
        data[_FROM_BYTES] = True
        return data

    def _fmu_state_problem(self, state: Any) -> Optional[str]:
        """Why ``state`` is not restored into this instance, or ``None`` (see above)."""
        if not isinstance(state, dict):
            return f"not an FMU state of {self.modelName}"
        fmu = state.get("__fmu__")
        if fmu is not None and fmu != self.modelName:
            return f"the FMU state belongs to the FMU {fmu!r}, not to this FMU {self.modelName}"
        if state.get(_FROM_BYTES) in (None, _CHECKED):
            return None                          # taken by fmi2GetFMUstate, or checked already
        if _MALFORMED in state:
            return f"malformed FMU state ({state[_MALFORMED]})"
        by_name = {v.name: v for v in self.vars.values()}
        unknown = sorted(set(state) - set(by_name) - _STATE_KEYS - {_FROM_BYTES})
        missing = sorted(set(by_name) - set(state)) + sorted(_STATE_KEYS - set(state))
        if unknown or missing:
            return (f"malformed FMU state: {len(unknown)} unknown entries ({', '.join(unknown[:3])}), "
                    f"{len(missing)} missing ({', '.join(missing[:3])})")
        for name, var in by_name.items():
            value = state[name]
            if not _STATE_VALUE_OK[type(var)](value):
                return f"{name} = {value!r} is not {article(type(var).__name__)} value"
            if var.variability == Fmi2Variability.constant and value != var.getter():
                return f"the constant {name} differs from this FMU's: a state of another build"
            info = self.variable_decls.get(name)
            problem = info.range_problem(value) if info is not None else None
            if problem is not None:
                return problem
        if state["__fmi_state__"] not in states.SLAVE_STATES or not isinstance(state["__initialized__"], bool):
            return "malformed FMU state: __fmi_state__ or __initialized__"
        values = {name: state[name] for name, var in by_name.items() if var.causality in FREE}
        problem = self._restored_state_problem(values, state["__internal__"], state["__initialized__"])
        return None if problem is None else one_line(problem)

    def _check_fmu_state(self, state: Any) -> None:
        """Refuse (log, and raise :class:`RestoreError` with ``fmi_error_status``) a state that
        :meth:`_fmu_state_problem` does not accept; the native wrapper calls it at
        ``fmi2DeSerializeFMUstate`` and before ``fmi2SetFMUstate``."""
        problem = self._fmu_state_problem(state)
        if problem is not None:
            self._refuse(f"FMU state refused, nothing was changed: {problem}", RestoreError)
        elif isinstance(state, dict) and state.get(_FROM_BYTES) is True:
            state[_FROM_BYTES] = _CHECKED

    def _restored_state_problem(self, values: dict[str, Any], internal: Any,
                                initialized: bool) -> Optional[str]:
        """Hook: why a deserialized state cannot be restored, or ``None`` if it can.

        ``values`` are its parameters and inputs, ``internal`` what :meth:`_internal_state`
        returned, ``initialized`` whether the instance was initialized: a slave checks here
        what its initialization would check of these values, and that ``internal`` restores
        without an error.  Default: only a state taken before the initialization (with the
        default empty internal state) is restored from bytes."""
        if initialized or internal != {}:
            return f"{self.modelName} does not restore the state of an initialized instance from bytes"
        return None

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        problem = self._fmu_state_problem(state)
        if problem is not None:
            self._refuse(f"FMU state refused, nothing was changed: {problem}", RestoreError)
            return
        state = dict(state)
        for key in (_FROM_BYTES, "__fmu__"):
            state.pop(key, None)
        internal = state.pop("__internal__", {})
        self._initialized = bool(state.pop("__initialized__", self._initialized))
        fmi_state = state.pop("__fmi_state__", self._state)
        if fmi_state in states.SLAVE_STATES:
            self._set_state(next(s for s in states.SLAVE_STATES if s == fmi_state))   # the module's string
        self._accepted_step = math.nan
        by_name = {v.name: v for v in self.vars.values()}
        for name, value in state.items():
            var = by_name.get(name)
            if var is not None and var.setter is not None:
                var.setter(value)
        self._restore_internal_state(internal)
