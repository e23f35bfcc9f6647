"""FMU slave ``ShaftControllerCurrent``: discrete flatness-based controller + observer, currents out."""
from maglev_control.slave import ControllerSlaveBase
from maglev_fmi import pin_slave_module


class ShaftControllerCurrent(ControllerSlaveBase):
    """Discrete flatness-based tracking controller with time-varying complex observer (sections 3-5)."""

    description = ("Discrete-time flatness-based controller (mean-value or quasi-continuous "
                   "discretization) with disturbance-extended complex observers for the levitated "
                   "shaft; coil currents out (von Loewis, Rudolph, Woittennek, sections 3-5)")


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
