"""The FMI co-simulation state machine, declared once (docs/design.md section 10).

FMI 2.0 co-simulation (standard section 4.2.4) and FMI 3.0 co-simulation without event mode
(section 4.3) share one machine: Instantiated -> Initialization Mode -> Step Mode (FMI 2.0:
stepComplete) -> Terminated, with stepFailed after a discarded step and Error after a failed
call.  An FMI 3.0 call is allowed where its FMI 2.0 counterpart is (``fmi3EnterInitializationMode``
where ``fmi2SetupExperiment`` and ``fmi2EnterInitializationMode`` are, ``fmi3GetFloat64`` where
``fmi2GetReal`` is, ...).

Two implementations read this table: :class:`maglev_fmi.ModelSlave` (the Python path, the only
one under PythonFMU's own binary) through :func:`allowed` and :func:`after`, and the project's
native wrapper through ``orchestrator/fmu_build/native/fmi_states.h``, which :func:`c_header` writes
(``python -m maglev_fmi.states > orchestrator/fmu_build/native/fmi_states.h``; a test keeps the file
equal to the table).  A state or a rule is changed here, and only here.

Standard library only: this module is bundled into every FMU.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = ["State", "Operation", "STATES", "OPERATIONS", "INSTANTIATED", "INITIALIZATION",
           "STEP", "STEP_FAILED", "TERMINATED", "ERROR", "SLAVE_STATES", "state", "when", "allowed",
           "after", "c_header"]


@dataclass(frozen=True)
class State:
    """One state of the machine.

    Attributes
    ----------
    key : str
        The name in Python (:attr:`maglev_fmi.ModelSlave._state`, and in the FMU states it
        saves: keep it stable).
    c_name : str
        The enumerator in ``fmi_states.h``.
    fmi2, fmi3 : str
        The state's name in the FMI 2.0 and FMI 3.0 standards (the native wrapper's messages).
    when : str
        How a refusal names the state after the function's name ("fmi2DoStep <when> is not
        allowed").
    """

    key: str
    c_name: str
    fmi2: str
    fmi3: str
    when: str


@dataclass(frozen=True)
class Operation:
    """One kind of FMI call and the states that allow it.

    Attributes
    ----------
    key : str
        The name in Python (:func:`allowed`).
    c_name : str
        The enumerator in ``fmi_states.h``.
    calls : tuple of str
        The FMI 2.0 and FMI 3.0 functions of this kind.
    allowed_in : tuple of str
        Keys of the states in which the call is allowed.
    after : str or None
        Key of the state after the call succeeded, ``None``: unchanged.
    """

    key: str
    c_name: str
    calls: tuple[str, ...]
    allowed_in: tuple[str, ...]
    after: Optional[str] = None


STATES: tuple[State, ...] = (
    State("instantiated", "ST_INSTANTIATED", "Instantiated", "Instantiated",
          "before fmi2EnterInitializationMode"),
    State("initialization", "ST_INIT_MODE", "InitializationMode", "InitializationMode",
          "in Initialization Mode"),
    State("step", "ST_STEP_COMPLETE", "StepComplete", "StepMode",
          "after fmi2ExitInitializationMode"),
    State("step_failed", "ST_STEP_FAILED", "StepFailed", "StepMode after a discarded step",
          "after a discarded fmi2DoStep"),
    State("terminated", "ST_TERMINATED", "Terminated", "Terminated", "after fmi2Terminate"),
    State("error", "ST_ERROR", "Error", "Error", "after an error"),
)
INSTANTIATED, INITIALIZATION, STEP, STEP_FAILED, TERMINATED, ERROR = (s.key for s in STATES)
#: the states the Python slave takes (and restores from an FMU state): it never enters
#: StepFailed or Error (a refused step changes nothing; PythonFMU's binary has no such states)
SLAVE_STATES = (INSTANTIATED, INITIALIZATION, STEP, TERMINATED)

#: every state but Instantiated (FMI 2.0 4.2.4: variables are read from Initialization Mode on)
_READABLE = (INITIALIZATION, STEP, STEP_FAILED, TERMINATED, ERROR)
OPERATIONS: tuple[Operation, ...] = (
    Operation("setup", "OP_SETUP", ("fmi2SetupExperiment",), (INSTANTIATED,)),
    Operation("enter_init", "OP_ENTER_INIT", ("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"),
              (INSTANTIATED,), INITIALIZATION),
    Operation("exit_init", "OP_EXIT_INIT", ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"),
              (INITIALIZATION,), STEP),
    Operation("do_step", "OP_DO_STEP", ("fmi2DoStep", "fmi3DoStep"), (STEP,), STEP),
    Operation("terminate", "OP_TERMINATE", ("fmi2Terminate", "fmi3Terminate"), (STEP, STEP_FAILED),
              TERMINATED),
    Operation("reset", "OP_RESET", ("fmi2Reset", "fmi3Reset"),
              (INSTANTIATED, INITIALIZATION, STEP, STEP_FAILED, TERMINATED, ERROR), INSTANTIATED),
    Operation("get", "OP_GET", ("fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
                                "fmi3GetFloat64", "fmi3GetInt32", "fmi3GetInt64", "fmi3GetBoolean",
                                "fmi3GetString"), _READABLE),
    Operation("set", "OP_SET", ("fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
                                "fmi3SetFloat64", "fmi3SetInt32", "fmi3SetInt64", "fmi3SetBoolean",
                                "fmi3SetString"), (INSTANTIATED, INITIALIZATION, STEP)),
    Operation("status", "OP_STATUS", ("fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
                                      "fmi2GetBooleanStatus", "fmi2GetStringStatus"),
              (STEP, STEP_FAILED, TERMINATED)),
    Operation("fmu_state", "OP_FMU_STATE", ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                                            "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
                                            "fmi2DeSerializeFMUstate", "fmi3GetFMUState",
                                            "fmi3SetFMUState", "fmi3FreeFMUState",
                                            "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState",
                                            "fmi3DeserializeFMUState"),
              (INSTANTIATED, INITIALIZATION, STEP, STEP_FAILED, TERMINATED, ERROR)),
)
_STATE = {s.key: s for s in STATES}
_OPERATION = {op.key: op for op in OPERATIONS}
_ALLOWED = {op.key: frozenset(op.allowed_in) for op in OPERATIONS}


def state(key: str) -> State:
    """The :class:`State` of ``key``.

    Raises
    ------
    KeyError
        If ``key`` is no state of :data:`STATES`.
    """
    return _STATE[key]


def when(key: str) -> str:
    """How a refusal names the state ``key`` (:attr:`State.when`)."""
    return _STATE[key].when


def allowed(state_key: str, operation: str) -> bool:
    """True if the call kind ``operation`` (an :class:`Operation` key) is allowed in the state
    ``state_key``.

    Raises
    ------
    KeyError
        If ``operation`` is no key of :data:`OPERATIONS`.
    """
    return state_key in _ALLOWED[operation]


def after(operation: str) -> Optional[str]:
    """Key of the state after ``operation`` succeeded (``None``: unchanged)."""
    return _OPERATION[operation].after


def c_header() -> str:
    """The C header of the table for the native wrapper (``orchestrator/fmu_build/native/fmi_states.h``):
    the state and operation enumerators, ``STATE_NAMES[fmi3][state]``, ``OP(op)`` masks,
    ``ALLOWED[state]`` (the mask of the operations each state allows) and ``STATE_AFTER[op]``
    (the state after a successful call, ``-1``: unchanged)."""
    def rows(items: list[str], indent: str = "    ") -> str:
        return "".join(f"{indent}{item},\n" for item in items)

    names = [f"{{{', '.join(_c_string(getattr(s, v)) for s in STATES)}}}" for v in ("fmi2", "fmi3")]
    masks = []
    for s in STATES:
        ops = [f"OP({op.c_name})" for op in OPERATIONS if s.key in op.allowed_in]
        masks.append(f"[{s.c_name}] = " + (" | ".join(ops) if ops else "0u"))
    afters = [f"[{op.c_name}] = {_STATE[op.after].c_name if op.after else -1}" for op in OPERATIONS]
    calls = "".join(f" *   {op.c_name}: {', '.join(op.calls)}\n" for op in OPERATIONS)
    return (
        "/* The FMI co-simulation state machine (FMI 2.0 section 4.2.4; FMI 3.0 section 4.3 without\n"
        " * event mode).  Generated from models/maglev_fmi/states.py by\n"
        " * `python -m maglev_fmi.states > orchestrator/fmu_build/native/fmi_states.h`; do not edit (a test\n"
        " * compares this file with the table).  The operations:\n"
        f"{calls} */\n"
        "#ifndef MAGLEV_FMI_STATES_H\n#define MAGLEV_FMI_STATES_H\n\n"
        f"enum {{\n{rows([s.c_name for s in STATES])}    N_STATES\n}};\n"
        f"static const char *const STATE_NAMES[2][N_STATES] = {{\n{rows(names)}}};\n"
        f"enum {{\n{rows([op.c_name for op in OPERATIONS])}    N_OPERATIONS\n}};\n"
        "#define OP(x) (1u << (x))\n"
        f"static const unsigned ALLOWED[N_STATES] = {{\n{rows(masks)}}};\n"
        f"static const int STATE_AFTER[N_OPERATIONS] = {{\n{rows(afters)}}};\n\n"
        "#endif\n")


def _c_string(text: str) -> str:
    if any(c in text for c in '"\\\n') or not text.isascii():
        raise ValueError(f"state name {text!r} is no plain C string")
    return f'"{text}"'


if __name__ == "__main__":
    import sys

    sys.stdout.write(c_header())
