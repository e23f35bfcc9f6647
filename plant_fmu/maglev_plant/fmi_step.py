"""The plant FMUs' communication step as one compiled kernel (docs/native_wrapper.md).

:func:`plant_fmi_step` does what ``fmi2DoStep`` of the plant FMUs does, on packed arrays: the
inputs held over the step, the integration (:func:`~maglev_plant.integrator.plant_step`) and
the outputs at its end (:func:`plant_outputs`: the true coordinates, the sensor signals of
eq. (4) with runout or through the anti-aliasing filter, a failed sensor, spin rate and angle,
touchdown, the Joule losses and, voltage plant, the coil currents of eq. (32)).  The slave's
Python ``do_step`` calls it with the FMU's variables packed; the native FMI wrapper calls the
same code through the C entry :data:`PLANT_ENTRY` without the interpreter.  Sensor noise and
quantization are drawn by numpy's generator in Python: a plant with noise has no compiled
step path (its steps take the Python path, which runs this kernel and adds the noise).

Packed arrays besides the simulator's (``m``: :data:`maglev_shaft.layout.MODEL`, ``x``, ``u``:
:data:`maglev_shaft.dynamics.INPUTS`, ``out``: :data:`~maglev_plant.integrator.STEP`):

* ``inputs``: the FMU's Real inputs in declared order (coil, torque, force), as ``u`` holds them;
* ``outputs``: its Real outputs in declared order: sensors, the voltage plant's currents, the
  true coordinates, touchdown and losses;
* ``pstate``: :data:`PSTATE`, the simulator's counters and the settings the step reads.
"""
from __future__ import annotations

import numpy as np

from maglev_fmi.compiled import DEFER, DONE, FAILED
from maglev_shaft._jit import JIT_ENABLED, entry_point, njit
from maglev_shaft.amplifier import limited_command
from maglev_shaft.arrays import Array
from maglev_shaft.dynamics import INPUTS, sensor_inputs
from maglev_shaft.geometry import air_gaps, sensor_signals
from maglev_shaft.layout import MODEL, Layout
from maglev_shaft.magnetics import current_from_flux, joule_losses, saturation_current_factor
from maglev_shaft.status import OK

from .integrator import STEP, plant_step

if JIT_ENABLED:
    from numba.np.numpy_support import carray  # the entry's view of the arrays (compiled code only)

__all__ = ["PLANT_ENTRY", "PSTATE", "plant_fmi_step", "plant_outputs"]

#: what the step carries besides the simulator's arrays: the failed sensor (0 = none, the
#: tunable ``sensor_dropout``), the Runge-Kutta stages so far, touchdown in the last step, and
#: flags of the simulator's options: sensor runout, saturation of the iron; ``outputs_only``: the
#: next call (of any ``t``, ``h``) computes the outputs of the present state only (the
#: initialization)
PSTATE = Layout("plant_step_state", [("dropout", 1), ("steps", 1), ("touchdown", 1), ("runout", 1),
                                     ("saturation", 1), ("outputs_only", 1)])

_N_HELD = INPUTS.at("i_amp")          # coil, D_phi, F_dist come first
_N_INPUTS = INPUTS.size
_COIL, _I_AMP = INPUTS.offsets("coil", "i_amp")
_ST_STATUS, _ST_TOUCH, _ST_STAGES = STEP.offsets("status", "touchdown", "stages")
_K, _R, _L_MV, _L_MH, _VOLTAGE, _X_AMP, _X_AAF, _AAF_ORDER, _AMP_TAU, _AMP_I_MAX, _SAT_N, _SAT_PSI = MODEL.offsets(
    "k", "R", "l_mv", "l_mh", "voltage", "x_amp", "x_aaf", "aaf_order", "amp_tau", "amp_i_max", "sat_n", "sat_psi")
_P_DROPOUT, _P_STEPS, _P_TOUCH, _P_RUNOUT, _P_SAT, _P_ONLY = PSTATE.offsets(
    "dropout", "steps", "touchdown", "runout", "saturation", "outputs_only")
_N_SENSOR = 7                          # X, Y_mv, Y_mh, Z_mv, Z_mh, omega, phi


@njit
def plant_outputs(m: Array, x: Array, u: Array, pstate: Array, outputs: Array) -> None:
    """The outputs now (see the module docstring), in declared order, without noise."""
    n_cur = outputs.size - _N_SENSOR - 6              # 10 for the voltage plant, else 0
    x_aaf = int(m[_X_AAF])
    if x_aaf > 0:                                     # the anti-aliasing filter's outputs
        order = int(m[_AAF_ORDER])
        for j in range(5):
            outputs[j] = x[x_aaf + j * order]
    elif pstate[_P_RUNOUT] != 0.0:                    # eq. (4) and the runout at phi
        y = np.empty(5)
        sensor_inputs(m, x[:6], np.zeros(_N_INPUTS), y)      # no noise
        for j in range(5):
            outputs[j] = y[j]
    else:                                             # eq. (4)
        outputs[0] = x[0]
        ys = sensor_signals(x[1], x[2], x[3], x[4], m[_L_MV], m[_L_MH])
        for j in range(4):
            outputs[1 + j] = ys[j]
    dropout = int(pstate[_P_DROPOUT])
    if 1 <= dropout <= 5:
        outputs[dropout - 1] = np.nan
    outputs[5] = x[11]
    outputs[6] = x[5]
    i = np.empty(10)
    if m[_VOLTAGE] != 0.0:                            # eq. (32), with the saturation knee
        gaps = np.empty(10)
        air_gaps(m, x[:6], gaps)
        for c in range(10):
            i[c] = current_from_flux(m[_K + c], x[12 + c], gaps[c])
        if pstate[_P_SAT] != 0.0:
            n = m[_SAT_N]
            for c in range(10):
                i[c] = i[c] * saturation_current_factor(x[12 + c] / m[_SAT_PSI + c], n)
    else:
        x_amp = int(m[_X_AMP])
        for c in range(10):
            if x_amp > 0:                             # the slew-limited amplifier states
                i[c] = x[x_amp + c]
            elif m[_AMP_TAU] > 0.0:                   # the lagging amplifiers
                i[c] = u[_I_AMP + c]
            else:                                     # the (limited) commands
                i[c] = limited_command(u[_COIL + c], m[_AMP_I_MAX])
    for c in range(n_cur):
        outputs[_N_SENSOR + c] = i[c]
    base = _N_SENSOR + n_cur
    for j in range(4):
        outputs[base + j] = x[1 + j]
    outputs[base + 4] = pstate[_P_TOUCH]
    outputs[base + 5] = joule_losses(m[_R:_R + 10], i)


@njit
def plant_fmi_step(m: Array, x: Array, u: Array, inputs: Array, outputs: Array, pstate: Array, out: Array,
                   t: float, h: float) -> int:
    """One ``fmi2DoStep(t, h)`` of the plant FMUs (see the module docstring); returns a code of
    :mod:`maglev_fmi.compiled`: :data:`~maglev_fmi.compiled.DEFER` (nothing changed) for a
    non-finite input, which the slave's Python step refuses with its message; ``FAILED +
    status`` (the state unchanged) where the model cannot complete the step.  With
    ``pstate[outputs_only]`` only the outputs of the present state (the initialization)."""
    if pstate[_P_ONLY] != 0.0:
        pstate[_P_ONLY] = 0.0
        plant_outputs(m, x, u, pstate, outputs)
        return DONE
    for j in range(inputs.size):
        if not np.isfinite(inputs[j]):
            return DEFER
    for j in range(_N_HELD):
        u[j] = inputs[j]
    xn = plant_step(m, x, u, h, out)
    pstate[_P_STEPS] += out[_ST_STAGES]
    status = int(out[_ST_STATUS])
    if status != OK:
        return FAILED + status
    for c in range(x.size):
        x[c] = xn[c]
    pstate[_P_TOUCH] = out[_ST_TOUCH]
    plant_outputs(m, x, u, pstate, outputs)
    return DONE


@entry_point
def _plant_entry(t, h, arrays, sizes):  # type: ignore[no-untyped-def]  # compiled code only
    s = sizes
    return plant_fmi_step(carray(arrays[0], (s[0],), np.float64), carray(arrays[1], (s[1],), np.float64),
                          carray(arrays[2], (s[2],), np.float64), carray(arrays[3], (s[3],), np.float64),
                          carray(arrays[4], (s[4],), np.float64), carray(arrays[5], (s[5],), np.float64),
                          carray(arrays[6], (s[6],), np.float64), t, h)


#: the C entry of :func:`plant_fmi_step` (compiled on first use; ``maglev_shaft._jit.ENTRY_SIGNATURE``)
PLANT_ENTRY = _plant_entry
