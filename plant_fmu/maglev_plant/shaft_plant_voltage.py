"""FMU slave ``ShaftPlantVoltage``: the shaft driven by coil voltages (flux linkages as states)."""
import numpy as np

from maglev_fmi import pin_slave_module
from maglev_plant.slave import ShaftPlantBase
from maglev_shaft import COILS


class ShaftPlantVoltage(ShaftPlantBase):
    """Levitated rotating shaft with coil flux dynamics (paper eqs. 1-4, 31-33), voltages in."""

    description = ("Electromagnetically levitated rotating shaft on five magnet pairs, coil "
                   "voltages in, flux linkages as states (von Loewis, Rudolph, Woittennek, eqs. 1-4, 31-33)")
    mode = "voltage"
    coil_input = ("u", "V", "voltage")

    def _declare_extra_outputs(self) -> None:
        self._current_names = [f"i_{c}" for c in COILS]
        for c, name in zip(COILS, self._current_names, strict=True):
            self.declare(name, "output", "A", f"measured current of coil {c}, from eq. (32)", 0.0)

    def _update_extra_outputs(self, currents: np.ndarray) -> None:
        # the coil currents of eq. (32) (ShaftSimulator.coil_currents in voltage mode)
        vars(self).update(zip(self._current_names, currents.tolist(), strict=True))


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
