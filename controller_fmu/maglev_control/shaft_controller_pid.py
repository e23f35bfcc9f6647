"""FMU slave ``ShaftControllerPID``: decentralized PID per bearing axis around a bias current."""
from pythonfmu.enums import Fmi2Status

from maglev_control.pid import POLE_PLACEMENT, PidController
from maglev_control.slave import ControllerSlaveBase
from maglev_fmi import pin_slave_module


class ShaftControllerPID(ControllerSlaveBase):
    """A decentralized PID baseline (not in the paper): one PID loop per bearing axis around the
    bias current ``i0``, tuned at initialization by min-max of the sampled sensitivity (or by the
    earlier pole placement, ``tuning``); the interface of ``ShaftControllerCurrent``
    (maglev_control.pid, docs/design.md section 4.6)."""

    description = ("Decentralized discrete PID control per bearing axis around a bias current i0, force law "
                   "(2) linearized at the centre, gains tuned at initialization for the smallest peak of the "
                   "sampled sensitivity per axis (ISO 14839-3) or by pole placement; coil currents out; same "
                   "interface as ShaftControllerCurrent (baseline for the flatness-based control of von Loewis, "
                   "Rudolph, Woittennek)")
    mode = "pid"
    s0: float       # FMI parameter (declared by the base class from the parameter table)

    def _initialize(self) -> None:
        super()._initialize()
        ctl = self.ctl
        assert isinstance(ctl, PidController)
        who = f"{self.modelName} '{self.instance_name}'"
        if ctl.pid.tuning == POLE_PLACEMENT:
            rates = ctl.placed_rates
            s0 = float(self.s0)
            if min(rates.values()) < s0:
                self.log(f"{who}: s0 = {s0:g} rad/s is not placeable with one period of delay; placed "
                         + ", ".join(f"{p} {s:.0f}" for p, s in rates.items()) + " rad/s", Fmi2Status.ok)
        self.log(f"{who}: tuning {'pole_placement' if ctl.pid.tuning == POLE_PLACEMENT else 'robust'}, "
                 f"i0 = {ctl.pid.i0:g} A; closed-form max|S| per axis at standstill: "
                 + ", ".join(f"{m.pair} {m.peak:.2f} ({m.zone}, {m.phase_margin_deg:.0f} deg)" for m in ctl.margins),
                 Fmi2Status.ok)
        for w in ctl.warnings:
            self.log(f"{who}: {w}", Fmi2Status.warning)


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
