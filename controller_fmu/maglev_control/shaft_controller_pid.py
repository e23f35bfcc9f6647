"""FMU slave ``ShaftControllerPID``: decentralized PID per bearing axis around a bias current."""
from pythonfmu.enums import Fmi2Status

from maglev_control.pid import PidController
from maglev_control.slave import ControllerSlaveBase
from maglev_fmi import pin_slave_module


class ShaftControllerPID(ControllerSlaveBase):
    """The industry's baseline (not in the paper): one PID loop per bearing axis around the bias
    current ``i0``, tuned by pole placement on the linearized, sampled, delayed loop; the
    interface of ``ShaftControllerCurrent`` (maglev_control.pid)."""

    description = ("Decentralized discrete PID control per bearing axis around a bias current i0, force law "
                   "(2) linearized at the centre, gains by pole placement at s0 where the one-period delay "
                   "allows it; coil currents out; same interface as ShaftControllerCurrent (baseline for the "
                   "flatness-based control of von Loewis, Rudolph, Woittennek)")
    coil_output = ("i", "A", "current")
    kind = "pid"
    s0: float       # FMI parameter (declared by the base class from the parameter table)

    def _initialize(self) -> None:
        super()._initialize()
        assert isinstance(self.ctl, PidController)
        rates = self.ctl.placed_rates
        s0 = float(self.s0)
        if min(rates.values()) < s0:
            self.log(f"{self.modelName} '{self.instance_name}': s0 = {s0:g} rad/s is not placeable with one "
                     "period of delay; placed " + ", ".join(f"{p} {s:.0f}" for p, s in rates.items()) + " rad/s",
                     Fmi2Status.ok)


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
