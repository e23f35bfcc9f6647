"""The interface of the plant FMUs, declared once (:class:`maglev_fmi.FmuDeclaration`).

``ShaftPlantCurrent`` and ``ShaftPlantVoltage`` differ in their coil inputs (currents ``i_<c>``
[A] or voltages ``u_<c>`` [V]), the voltage plant's measured currents ``i_<c>`` and its initial
flux parameters.  Port groups (the packed layouts of :class:`maglev_plant.slave.ShaftPlantBase`):

========== ======= =====================================================================
group      side    ports
========== ======= =====================================================================
coil       input   ``i_<c>`` or ``u_<c>``, held over the communication step
torque     input   ``D_phi``
force      input   ``F_dist_x``, ``F_dist_y``, ``F_dist_z``
sensor     output  :data:`maglev_shaft.SENSOR_SIGNALS` (measured, eq. (4))
current    output  ``i_<c>`` of the voltage plant, eq. (32)
truth      output  ``Y``, ``Z``, ``psi``, ``theta`` (diagnostics)
status     output  ``touchdown``, ``P_loss``
========== ======= =====================================================================
"""
from __future__ import annotations

from maglev_fmi import FmuDeclaration, Port
from maglev_shaft import COILS, SENSOR_SIGNALS

from .builder import plant_parameters

__all__ = ["MODEL_NAMES", "plant_declaration"]

#: the model name of each plant mode
MODEL_NAMES = {"current": "ShaftPlantCurrent", "voltage": "ShaftPlantVoltage"}
#: symbol, unit and meaning of the coil inputs of each mode
_COIL_INPUT = {"current": ("i", "A", "current"), "voltage": ("u", "V", "voltage")}


def plant_declaration(mode: str) -> FmuDeclaration:
    """The interface of the ``"current"`` or ``"voltage"`` plant FMU: its parameters
    (:func:`maglev_plant.builder.plant_parameters`) and its ports, in FMU order."""
    sym, unit, what = _COIL_INPUT[mode]
    ports = [Port(f"{sym}_{c}", "input", unit, f"coil {what} of coil {c}, held over the communication step", "coil")
             for c in COILS]
    ports.append(Port("D_phi", "input", "N.m", "motor torque D_phi about the spin axis, eq. (1f)", "torque"))
    ports += [Port(f"F_dist_{axis}", "input", "N", f"external disturbance force at G along {axis}", "force")
              for axis in "xyz"]
    ports += [Port(name, "output", u, description, "sensor") for name, u, description in SENSOR_SIGNALS]
    if mode == "voltage":
        ports += [Port(f"i_{c}", "output", "A", f"measured current of coil {c}, from eq. (32)", "current")
                  for c in COILS]
    ports += [
        Port("Y", "output", "m", "true position Y of the centre of mass (diagnostics)", "truth"),
        Port("Z", "output", "m", "true position Z of the centre of mass (diagnostics)", "truth"),
        Port("psi", "output", "rad", "true tilt angle psi (diagnostics)", "truth"),
        Port("theta", "output", "rad", "true tilt angle theta (diagnostics)", "truth"),
        Port("touchdown", "output", "1", "1 while the shaft touches a backup bearing during the last step, else 0",
             "status"),
        Port("P_loss", "output", "W", "Joule losses sum_c R_c i_c^2 in the coils", "status"),
    ]
    return FmuDeclaration(MODEL_NAMES[mode], plant_parameters(mode), tuple(ports))
