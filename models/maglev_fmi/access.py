"""Bulk variable access of :class:`maglev_fmi.ModelSlave`: ``fmi2Get*``/``fmi2Set*`` planned once
per list of value references and FMI state.

PythonFMU's get_real/set_real look every variable up, check its type and call a getter or
setter lambda per value.  A master asks for the same value references every step, so for
each function and list of references the work is planned once per FMI state: the checks
(known value references, type, whether the state allows the call and the setting of each
variable, FMI 2.0 section 4.2.4), then, for attribute-backed Real variables (declared without
getter/setter), one ``operator.attrgetter`` to read and one ``__dict__.update`` to write;
anything else goes through the variables' own getters/setters.  A refused call gets a plan
that reports it.  :meth:`maglev_fmi.ModelSlave._set_state` drops the plans.
"""
from __future__ import annotations

import operator
from typing import TYPE_CHECKING, Any, Callable, Optional

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability

from . import states
from .errors import FmiCallError, FmiStateError, VariableAccessError, VariableTypeError
from .variables import COMPUTED, CONVERT, FREE, KIND_CLASS, PLACEHOLDER, VariableDecl, article

__all__ = ["PlannedAccess"]


class PlannedAccess(Fmi2Slave):
    """The getters and setters of :class:`maglev_fmi.ModelSlave` (a mixin; see the module
    docstring)."""

    _state: str
    _plain_attributes: set[str]
    _describing: bool
    variable_decls: dict[str, VariableDecl]

    if TYPE_CHECKING:
        def _refuse(self, message: str, error: type[FmiCallError]) -> None: ...

        def _build_for_initialization_mode(self) -> bool: ...

    def _set_refusal(self, var: Any) -> Optional[str]:
        """Why the current state does not allow setting ``var`` (FMI 2.0, 4.2.4), or ``None``."""
        caus, variability = var.causality, var.variability
        what = f"{var.name} ({caus.name if caus else 'local'}, {variability.name if variability else 'continuous'})"
        if variability == Fmi2Variability.constant:
            return f"{what} is a constant"
        if caus not in FREE or var.setter is None:
            return f"{what} is computed by the model: only parameters and inputs can be set"
        if not states.allowed(self._state, "set"):
            return f"{what} cannot be set {states.when(self._state)}"
        if (self._state == states.STEP and caus == Fmi2Causality.parameter
                and variability != Fmi2Variability.tunable):
            return (f"{what} cannot be set after fmi2ExitInitializationMode: only inputs and "
                    "tunable parameters can")
        return None

    def _plan(self, kind: str, vrs: list[int], setting: bool) -> Callable[..., Any]:
        # plans take the instance as an argument: no reference cycle through the instance
        cache = vars(self).setdefault("_plans", {})
        key = (kind, setting, tuple(vrs))
        plan = cache.get(key)
        if plan is None:
            plan = cache[key] = self._make_plan(kind, key[2], setting)
        return plan

    def _make_plan(self, kind: str, vrs: tuple[int, ...], setting: bool) -> Callable[..., Any]:
        function = f"fmi2{'Set' if setting else 'Get'}{kind}"
        cls = KIND_CLASS[kind]
        if (not setting and vrs and not states.allowed(self._state, "get")
                and not self._describing):
            return self._refusal_plan(kind, setting, f"{function} {states.when(self._state)} is not "
                                      "allowed", FmiStateError)
        variables = []
        for vr in vrs:
            var = self.vars.get(vr) if isinstance(vr, int) else None
            if var is None:
                return self._refusal_plan(kind, setting, f"{function}: unknown value reference {vr!r}",
                                          VariableAccessError)
            if not isinstance(var, cls):
                return self._refusal_plan(
                    kind, setting, f"{function}: value reference {vr} ({var.name}) is "
                    f"{article(type(var).__name__)}, not {article(kind)}", VariableTypeError)
            if setting:
                why = self._set_refusal(var)
                if why is not None:
                    return self._refusal_plan(kind, setting,
                                              f"{function} refused: {why}",
                                              VariableAccessError)
            variables.append(var)
        names = tuple(v.name for v in variables)
        plain = kind == "Real" and all(
            n in self._plain_attributes and "." not in n and n in self.__dict__
            and not hasattr(type(self), n) for n in names)
        convert = CONVERT[kind]
        plan: Callable[..., Any]
        if setting and plain:
            def set_plain(obj: Any, _vrs: list[int], values: list[Any]) -> None:
                obj.__dict__.update(zip(names, values, strict=True))
            plan = set_plain
        elif setting:
            def set_each(obj: Any, vrs_: list[int], values: list[Any]) -> None:
                for vr, value in zip(vrs_, values, strict=True):
                    obj.vars[vr].setter(value)
            plan = set_each
        elif plain and len(names) > 1:
            get = operator.attrgetter(*names)

            def get_plain(obj: Any, _vrs: list[int]) -> list[Any]:
                return list(map(float, get(obj)))
            plan = get_plain
        else:
            def get_each(obj: Any, vrs_: list[int]) -> list[Any]:
                return [convert(obj.vars[vr].getter()) for vr in vrs_]
            plan = get_each
        bounded = [(i, info) for i, info in enumerate(self.variable_decls.get(n) for n in names)
                   if info is not None and (info.minimum is not None or info.maximum is not None)]
        if setting and bounded:
            write = plan

            def set_in_range(obj: Any, vrs_: list[int], values: list[Any]) -> None:
                for i, info in bounded:        # every value checked before any is written
                    problem = info.range_problem(values[i])
                    if problem is not None:
                        obj._refuse(f"{function} refused: {problem}", VariableAccessError)
                        return
                write(obj, vrs_, values)
            plan = set_in_range
        if (not setting and self._state == states.INITIALIZATION
                and any(v.causality in COMPUTED for v in variables)):
            read = plan

            def get_initialized(obj: Any, vrs_: list[int]) -> list[Any]:
                obj._build_for_initialization_mode()
                return read(obj, vrs_)
            plan = get_initialized
        return plan

    @staticmethod
    def _refusal_plan(kind: str, setting: bool, message: str,
                      error: type[FmiCallError]) -> Callable[..., Any]:
        placeholder = PLACEHOLDER[kind]
        if setting:
            def refuse_set(obj: Any, _vrs: list[int], _values: list[Any]) -> None:
                obj._refuse(message, error)
            return refuse_set

        def refuse_get(obj: Any, vrs_: list[int]) -> list[Any]:
            obj._refuse(message, error)
            return [placeholder] * len(vrs_)
        return refuse_get

    def get_real(self, vrs: list[int]) -> list[float]:
        """``fmi2GetReal``, planned once per list of value references (see above)."""
        return self._plan("Real", vrs, False)(self, vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """``fmi2SetReal``, planned once per list of value references (see above)."""
        self._plan("Real", vrs, True)(self, vrs, values)

    def get_integer(self, vrs: list[int]) -> list[int]:
        """``fmi2GetInteger`` (checked like :meth:`get_real`)."""
        return self._plan("Integer", vrs, False)(self, vrs)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """``fmi2SetInteger`` (checked like :meth:`set_real`)."""
        self._plan("Integer", vrs, True)(self, vrs, values)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """``fmi2GetBoolean`` (checked like :meth:`get_real`)."""
        return self._plan("Boolean", vrs, False)(self, vrs)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """``fmi2SetBoolean`` (checked like :meth:`set_real`)."""
        self._plan("Boolean", vrs, True)(self, vrs, values)

    def get_string(self, vrs: list[int]) -> list[str]:
        """``fmi2GetString`` (checked like :meth:`get_real`)."""
        return self._plan("String", vrs, False)(self, vrs)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """``fmi2SetString`` (checked like :meth:`set_real`)."""
        self._plan("String", vrs, True)(self, vrs, values)
