"""FMU slave ``ShaftControllerVoltage``: the discrete controller with flux prediction, voltages out."""
import operator
from typing import Any

import numpy as np

from maglev_control.controller import Measurement
from maglev_control.slave import ControllerSlaveBase
from maglev_control.voltage import VoltageFlatnessController
from maglev_fmi import pin_slave_module


class ShaftControllerVoltage(ControllerSlaveBase):
    """Discrete flatness-based controller for the voltage-controlled shaft (paper section 6);
    interface :func:`maglev_control.interface.controller_declaration` ``("voltage")``."""

    description = ("Discrete-time flatness-based controller with flux prediction and smooth bias "
                   "allocation for the voltage-controlled levitated shaft; coil voltages out "
                   "(von Loewis, Rudolph, Woittennek, section 6)")
    mode = "voltage"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        decl = self._declaration
        self._read_currents = operator.attrgetter(*decl.layout("current"))
        self._wanted_names = decl.layout("wanted")

    def _measurement(self) -> Measurement:
        y = super()._measurement()
        y.currents = np.array(self._read_currents(self), dtype=float)
        return y

    def _show(self, out: Any) -> None:
        super()._show(out)
        assert isinstance(self.ctl, VoltageFlatnessController)
        vars(self).update(zip(self._wanted_names, self.ctl.wanted_currents.tolist(), strict=True))


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
