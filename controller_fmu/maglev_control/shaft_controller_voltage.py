"""FMU slave ``ShaftControllerVoltage``: the discrete controller with flux prediction, voltages out."""
from maglev_control.slave import ControllerSlaveBase
from maglev_fmi import pin_slave_module


class ShaftControllerVoltage(ControllerSlaveBase):
    """Discrete flatness-based controller for the voltage-controlled shaft (paper section 6);
    interface :func:`maglev_control.interface.controller_declaration` ``("voltage")``; its step is
    :func:`maglev_control.fmi_step.voltage_fmi_step` (the measured currents in, the wanted
    currents out)."""

    description = ("Discrete-time flatness-based controller with flux prediction and smooth bias "
                   "allocation for the voltage-controlled levitated shaft; coil voltages out "
                   "(von Loewis, Rudolph, Woittennek, section 6)")
    mode = "voltage"


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
