"""The interface of the controller FMUs, declared once (:class:`maglev_fmi.FmuDeclaration`).

``ShaftControllerCurrent`` and ``ShaftControllerPID`` have the same ports (the PID has its own
parameters); ``ShaftControllerVoltage`` has coil voltages ``u_<c>`` [V] out, the measured coil
currents ``i_<c>`` in and the wanted currents ``i_wanted_<c>`` out.  Every controller's sampling
period is its parameter ``Ta`` (docs/design.md section 7).  Port groups (the packed layouts of
:class:`maglev_control.slave.ControllerSlaveBase`), for the axes ``ax`` of ``X, Y, Z, psi,
theta`` and the bearing axes ``x, vy, hy, vz, hz``:

============== ======= ==================================================================
group          side    ports
============== ======= ==================================================================
sensor         input   :data:`maglev_shaft.SENSOR_SIGNALS` (NaN allowed: a failed sensor)
current        input   ``i_<c>`` of the voltage controller (NaN allowed)
excitation     input   ``exc_<bearing axis>`` (sensitivity measurement, 0 = off)
coil           output  ``i_<c>`` or ``u_<c>``
torque         output  ``D_phi``
reference      output  ``<ax>_ref`` and ``phi_ref``
estimate       output  ``<ax>_hat``
rate           output  ``<ax>_dot_hat``
disturbance    output  ``beta_<ax>_hat``
observer_input output  ``nu_<ax>``
counter        output  ``n_saturated``, ``n_missing``, ``n_both_on``
sync           output  ``sync_<Y|Z|psi|theta>_hat``
sync_back      output  ``sync_back_<Y|Z|psi|theta>_hat``
force_law      output  ``F_ctl_<bearing axis>``
force_demand   output  ``F_cmd_<bearing axis>``
wanted         output  ``i_wanted_<c>`` of the voltage controller
============== ======= ==================================================================
"""
from __future__ import annotations

from maglev_fmi import FmuDeclaration, Port
from maglev_shaft import COILS, PAIRS, SENSOR_SIGNALS

from .builder import controller_parameters

__all__ = ["MODEL_NAMES", "controller_declaration", "AXES"]

#: the model name of each controller mode
MODEL_NAMES = {"current": "ShaftControllerCurrent", "voltage": "ShaftControllerVoltage", "pid": "ShaftControllerPID"}
#: the controlled coordinates (the flat outputs but the spin angle)
AXES = ("X", "Y", "Z", "psi", "theta")
_UNIT = {"X": "m", "Y": "m", "Z": "m", "psi": "rad", "theta": "rad", "phi": "rad"}
_RATE = {"m": "m/s", "rad": "rad/s"}
_ACC = {"m": "m/s2", "rad": "rad/s2"}
#: the synchronous amplitudes: (axis, part, complex coordinate)
_SYNC = (("Y", "real", "p"), ("Z", "imaginary", "p"), ("psi", "real", "chi"), ("theta", "imaginary", "chi"))


def controller_declaration(mode: str) -> FmuDeclaration:
    """The interface of the ``"current"``, ``"voltage"`` or ``"pid"`` controller FMU: its
    parameters (:func:`maglev_control.builder.controller_parameters`) and its ports, in FMU order."""
    voltage = mode == "voltage"
    ports = [Port(name, "input", unit, description, "sensor", nonfinite_ok=True)
             for name, unit, description in SENSOR_SIGNALS]
    if voltage:
        ports += [Port(f"i_{c}", "input", "A", f"measured current of coil {c}", "current", nonfinite_ok=True)
                  for c in COILS]
    ports += [Port(f"exc_{ax}", "input", "N",
                   f"excitation force added to the force demand of bearing axis {ax} after the control law, before "
                   "the allocation to the coils (sensitivity measurement; sampled with the sensors, applied with the "
                   "next input; 0 = off)", "excitation") for ax in PAIRS]
    sym, unit, what = ("u", "V", "voltage") if voltage else ("i", "A", "current")
    ports += [Port(f"{sym}_{c}", "output", unit, f"coil {what} of coil {c} for the current sampling period", "coil")
              for c in COILS]
    ports.append(Port("D_phi", "output", "N.m", "motor torque D_phi, eq. (5)", "torque"))
    ports += [Port(f"{ax}_ref", "output", _UNIT[ax],
                   f"reference {ax}_ref of the flat output at the current communication point", "reference")
              for ax in AXES + ("phi",)]
    ports += [Port(f"{ax}_hat", "output", _UNIT[ax], f"observer estimate of {ax} at the current sample (section 5.3)",
                   "estimate") for ax in AXES]
    ports += [Port(f"{ax}_dot_hat", "output", _RATE[_UNIT[ax]], f"observer estimate of the rate of {ax}", "rate")
              for ax in AXES]
    ports += [Port(f"beta_{ax}_hat", "output", _ACC[_UNIT[ax]],
                   f"estimated constant disturbance acceleration on {ax} (section 5.2)", "disturbance") for ax in AXES]
    ports += [Port(f"nu_{ax}", "output", _ACC[_UNIT[ax]],
                   f"observer input nu (30) on {ax} for the period of the current inputs (reading: nu_reading)",
                   "observer_input") for ax in AXES]
    ports += [
        Port("n_saturated", "output", "1", "number of samples so far at which a coil input was clipped to its limit",
             "counter"),
        Port("n_missing", "output", "1", "number of samples so far with a non-finite (failed) measurement, bridged by "
             "the observer's prediction", "counter"),
        Port("n_both_on", "output", "1", "number of sub-samples so far at which the law wanted both coils of a pair "
             "on (0 for the allocation (8) without bias currents)", "counter"),
    ]
    ports += [Port(f"sync_{ax}_hat", "output", _ACC[_UNIT[ax]],
                   f"{part} part of the estimated rotor-fixed amplitude d of the synchronous disturbance acceleration "
                   f"on {sub} (docs/design.md section 4.7; 0 while harmonic = 0)", "sync") for ax, part, sub in _SYNC]
    ports += [Port(f"sync_back_{ax}_hat", "output", _ACC[_UNIT[ax]],
                   f"{part} part of the estimated rotor-fixed amplitude d_b of the backward synchronous disturbance "
                   f"d_b e^(-j phi) on {sub} (docs/design.md section 4.7; 0 unless harmonic_backward)", "sync_back")
              for ax, part, sub in _SYNC]
    ports += [Port(f"F_ctl_{ax}", "output", "N", f"force demand of bearing axis {ax} by the control law for the "
                   "current sampling period, before the excitation exc is added", "force_law") for ax in PAIRS]
    ports += [Port(f"F_cmd_{ax}", "output", "N", f"force demand of bearing axis {ax} for the current sampling period "
                   "after the excitation: F_ctl + exc", "force_demand") for ax in PAIRS]
    if voltage:
        ports += [Port(f"i_wanted_{c}", "output", "A", f"current of coil {c} wanted at the end of the current period",
                       "wanted") for c in COILS]
    return FmuDeclaration(MODEL_NAMES[mode], controller_parameters(mode), tuple(ports), sampling_period="Ta")
