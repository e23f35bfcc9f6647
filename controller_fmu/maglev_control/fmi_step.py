"""The controller FMUs' communication step as one compiled kernel (docs/design.md section 7,
docs/native_wrapper.md).

:func:`current_fmi_step` and :func:`voltage_fmi_step` do what ``fmi2DoStep`` of the controller
FMUs does, on packed arrays: the timing of docs/design.md section 7 (a sample in the step that
starts on ``t_k = k Ta``, the result shown at the end of the step that reaches ``t_{k+1}``,
the reference at every other communication point), the tunable settings of the step, and the
sample itself (:func:`~maglev_control.current_law.current_sample`,
:func:`~maglev_control.voltage_law.voltage_sample`).  The slave's Python ``do_step`` calls them
with the FMU's variables packed; the native FMI wrapper calls the same code through the C
entries :data:`CURRENT_ENTRY` and :data:`VOLTAGE_ENTRY` without the interpreter.

Packed arrays besides those of the law (:mod:`maglev_control.estimation`):

* ``inputs``: the FMU's Real inputs in declared order, the sensors (:data:`maglev_shaft.SENSOR_NAMES`),
  the measured currents (voltage controller), the excitation forces;
* ``outputs``: its Real outputs in declared order (:data:`SHOWN`);
* ``clock``: :data:`CLOCK`, the start time, the pending result and the tunable settings;
* ``y``: the samples handed to the law (:data:`~maglev_control.estimation.SAMPLES`, without
  the currents for the current controller).
"""
from __future__ import annotations

import numpy as np

from maglev_fmi.compiled import DEFER, DONE, EVENT, FAILED
from maglev_shaft._jit import JIT_ENABLED, entry_point, njit
from maglev_shaft.arrays import Array, CArray
from maglev_shaft.geometry import SENSOR_NAMES
from maglev_shaft.layout import Layout
from maglev_shaft.status import OK

from .current_law import current_sample
from .estimation import LAW, OUT, STATE
from .trajectory import reference_at
from .voltage_law import voltage_sample

if JIT_ENABLED:
    from numba.np.numpy_support import carray  # the entries' view of the arrays (compiled code only)

__all__ = ["CLOCK", "CURRENT_ENTRY", "SHOWN", "VOLTAGE_ENTRY", "current_fmi_step", "show", "voltage_fmi_step"]

#: the Real outputs of a controller FMU in declared order, by port group (maglev_control.interface);
#: ``wanted`` only of the voltage controller
SHOWN = Layout("shown", [("coil", 10), ("torque", 1), ("reference", 6), ("estimate", 5), ("rate", 5),
                         ("disturbance", 5), ("observer_input", 5), ("counter", 3), ("sync", 4), ("sync_back", 4),
                         ("force_law", 5), ("force_demand", 5), ("wanted", 10)])
#: what the step carries besides the law's state: the start time of the experiment, the sample
#: whose result is pending (``pending_k``, ``pending`` 0/1), the tunable parameters
#: ``discretization``, ``levitation``, ``harmonic``, the missing-sensor flags before the
#: last sample, and the flag ``initialize``: the next call (of any ``t``, ``h``) is the
#: initialization instead of a step (:func:`_initialize`)
CLOCK = Layout("clock", [("start", 1), ("pending_k", 1), ("pending", 1), ("discretization", 1), ("levitation", 1),
                         ("harmonic", 1), ("missing_before", len(SENSOR_NAMES)), ("initialize", 1)])

_N_SENSORS = len(SENSOR_NAMES)
_TA = LAW.at("Ta")
_REF = LAW.size
_QUASI, _ENABLED, _HARMONIC, _EXC, _MISSING, _N_SAT, _N_MISSING, _N_BOTH = STATE.offsets(
    "quasi", "enabled", "harmonic", "exc", "missing", "n_saturated", "n_missing", "n_both_on")
(_O_COIL, _O_D, _O_R0, _O_Q, _O_V, _O_BETA, _O_NU, _O_SYNC, _O_SYNC_BACK, _O_FCTL, _O_WANTED) = OUT.offsets(
    "coil", "D_phi", "r0", "q_hat", "v_hat", "beta", "nu", "sync", "sync_back", "F_ctl", "wanted")
(_S_COIL, _S_D, _S_REF, _S_EST, _S_RATE, _S_DIST, _S_NU, _S_COUNT, _S_SYNC, _S_SYNC_BACK, _S_FLAW, _S_FCMD,
 _S_WANTED) = SHOWN.offsets("coil", "torque", "reference", "estimate", "rate", "disturbance", "observer_input",
                            "counter", "sync", "sync_back", "force_law", "force_demand", "wanted")
_C_START, _C_PENDING_K, _C_PENDING, _C_DISC, _C_LEV, _C_HARM, _C_MISSING, _C_INIT = CLOCK.offsets(
    "start", "pending_k", "pending", "discretization", "levitation", "harmonic", "missing_before", "initialize")
_START = STATE.at("start")


@njit
def show(state: Array, out: Array, outputs: Array) -> None:
    """The result of a sample (``out``, :data:`~maglev_control.estimation.OUT`) as the FMU's
    outputs (:data:`SHOWN`): the input of the period, the estimates at ``t_{k+1}``, the
    counters so far, the force demands before and after the excitation ``state[exc]``."""
    for i in range(10):
        outputs[_S_COIL + i] = out[_O_COIL + i]
    outputs[_S_D] = out[_O_D]
    for i in range(6):
        outputs[_S_REF + i] = out[_O_R0 + i]
    for i in range(5):
        outputs[_S_EST + i] = out[_O_Q + i]
        outputs[_S_RATE + i] = out[_O_V + i]
        outputs[_S_DIST + i] = out[_O_BETA + i]
        outputs[_S_NU + i] = out[_O_NU + i]
        outputs[_S_FLAW + i] = out[_O_FCTL + i]
        outputs[_S_FCMD + i] = out[_O_FCTL + i] + state[_EXC + i]
    outputs[_S_COUNT] = float(int(state[_N_SAT]))
    outputs[_S_COUNT + 1] = float(int(state[_N_MISSING]))
    outputs[_S_COUNT + 2] = float(int(state[_N_BOTH]))
    for i in range(4):
        outputs[_S_SYNC + i] = out[_O_SYNC + i]
        outputs[_S_SYNC_BACK + i] = out[_O_SYNC_BACK + i]
    if outputs.size > _S_WANTED:
        for i in range(10):
            outputs[_S_WANTED + i] = out[_O_WANTED + i]


@njit
def _begin(law: Array, state: Array, inputs: Array, clock: Array, y: Array, t: float) -> int:
    """The tunable settings into the law's state; at a sample instant the samples into ``y``
    and the excitation into the state, returning ``k`` (else -1)."""
    state[_QUASI] = 0.0 if int(clock[_C_DISC]) == 0 else 1.0
    state[_ENABLED] = 1.0 if clock[_C_LEV] != 0.0 else 0.0
    state[_HARMONIC] = float(int(clock[_C_HARM]))
    rel = (t - clock[_C_START]) / law[_TA]
    k = round(rel)
    if not abs(rel - k) < 1e-6:
        return -1
    n_exc = inputs.size - 5
    for i in range(5):
        state[_EXC + i] = inputs[n_exc + i]
    for i in range(y.size):
        y[i] = inputs[i]
    for i in range(_N_SENSORS):
        clock[_C_MISSING + i] = state[_MISSING + i]
    return k


@njit
def _finish(law: Array, state: Array, out: Array, outputs: Array, clock: Array, k: int, status: int,
            t_end: float) -> int:
    """After the sample ``k`` (``-1``: none) with ``status``: the pending result, then the outputs
    at ``t_end``: the result if it is due, else the reference (9)."""
    event = False
    if k >= 0:
        if status != OK:
            return FAILED + status
        clock[_C_PENDING_K] = float(k + 1)
        clock[_C_PENDING] = 1.0
        for i in range(_N_SENSORS):
            if clock[_C_MISSING + i] != state[_MISSING + i]:
                event = True
    end = (t_end - clock[_C_START]) / law[_TA]
    if clock[_C_PENDING] != 0.0 and abs(end - clock[_C_PENDING_K]) < 1e-6:
        show(state, out, outputs)
        clock[_C_PENDING] = 0.0
    else:
        r, rd, rdd = np.empty(6), np.empty(6), np.empty(6)
        reference_at(law[_REF:], t_end, r, rd, rdd)
        for i in range(6):
            outputs[_S_REF + i] = r[i]
    return EVENT if event else DONE


@njit
def _excitation_finite(inputs: Array) -> bool:
    """Whether the excitation forces (the last five inputs, the only ones that must be finite:
    a failed sensor is NaN) are finite; ``fmi2DoStep`` refuses the step otherwise."""
    for i in range(inputs.size - 5, inputs.size):
        if not np.isfinite(inputs[i]):
            return False
    return True


@njit
def _initialized(state: Array, out: Array, outputs: Array, clock: Array, status: int) -> int:
    """After the initial sample (``state[start]`` set, :meth:`DiscreteFlatnessController.initialize`):
    ``U_0`` and the initial estimate shown."""
    clock[_C_INIT] = 0.0
    if status != OK:
        return FAILED + status
    show(state, out, outputs)
    return DONE


@njit
def current_fmi_step(m: Array, law: Array, sub: Array, state: Array, obs: CArray, inputs: Array, outputs: Array,
                     clock: Array, out: Array, y: Array, t: float, h: float) -> int:
    """One ``fmi2DoStep(t, h)`` of the current controller FMU (see the module docstring), or with
    ``clock[initialize]`` its initialization (the initial sample at ``clock[start]``).

    Returns a code of :mod:`maglev_fmi.compiled` (:data:`~maglev_fmi.compiled.DEFER`, nothing
    changed, for a non-finite excitation: the slave's Python step refuses it with its message)."""
    if clock[_C_INIT] != 0.0:             # the initialization: U_0 from the reference at the start
        return _initialized(state, out, outputs, clock,
                            current_sample(m, law, sub, state, obs, y, clock[_C_START], out))
    if not _excitation_finite(inputs):
        return DEFER
    k = _begin(law, state, inputs, clock, y, t)
    status = OK
    if k >= 0:
        status = current_sample(m, law, sub, state, obs, y, clock[_C_START] + k * law[_TA], out)
    return _finish(law, state, out, outputs, clock, k, status, t + h)


@njit
def voltage_fmi_step(m: Array, law: Array, sub: Array, state: Array, obs: CArray, grid: Array, inputs: Array,
                     outputs: Array, clock: Array, out: Array, y: Array, t: float, h: float) -> int:
    """One ``fmi2DoStep(t, h)`` of the voltage controller FMU (see :func:`current_fmi_step`)."""
    if clock[_C_INIT] != 0.0:
        return _initialized(state, out, outputs, clock,
                            voltage_sample(m, law, sub, state, obs, grid, y, clock[_C_START], out))
    if not _excitation_finite(inputs):
        return DEFER
    k = _begin(law, state, inputs, clock, y, t)
    status = OK
    if k >= 0:
        status = voltage_sample(m, law, sub, state, obs, grid, y, clock[_C_START] + k * law[_TA], out)
    return _finish(law, state, out, outputs, clock, k, status, t + h)


@entry_point
def _current_entry(t, h, arrays, sizes):  # type: ignore[no-untyped-def]  # compiled code only
    s = sizes
    return current_fmi_step(carray(arrays[0], (s[0],), np.float64), carray(arrays[1], (s[1],), np.float64),
                            carray(arrays[2], (s[2], s[3]), np.float64), carray(arrays[3], (s[4],), np.float64),
                            carray(arrays[4], (s[5], s[6]), np.complex128), carray(arrays[5], (s[7],), np.float64),
                            carray(arrays[6], (s[8],), np.float64), carray(arrays[7], (s[9],), np.float64),
                            carray(arrays[8], (s[10],), np.float64), carray(arrays[9], (s[11],), np.float64), t, h)


@entry_point
def _voltage_entry(t, h, arrays, sizes):  # type: ignore[no-untyped-def]  # compiled code only
    s = sizes
    return voltage_fmi_step(carray(arrays[0], (s[0],), np.float64), carray(arrays[1], (s[1],), np.float64),
                            carray(arrays[2], (s[2], s[3]), np.float64), carray(arrays[3], (s[4],), np.float64),
                            carray(arrays[4], (s[5], s[6]), np.complex128),
                            carray(arrays[5], (s[7], s[8]), np.float64), carray(arrays[6], (s[9],), np.float64),
                            carray(arrays[7], (s[10],), np.float64), carray(arrays[8], (s[11],), np.float64),
                            carray(arrays[9], (s[12],), np.float64), carray(arrays[10], (s[13],), np.float64), t, h)


#: the C entries of the two kernels (compiled on first use; ``maglev_shaft._jit.ENTRY_SIGNATURE``)
CURRENT_ENTRY = _current_entry
VOLTAGE_ENTRY = _voltage_entry
