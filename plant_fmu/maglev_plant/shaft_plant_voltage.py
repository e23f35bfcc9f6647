"""FMU slave ``ShaftPlantVoltage``: the shaft driven by coil voltages (flux linkages as states)."""
from maglev_shaft import COILS
from maglev_plant.slave import ShaftPlantBase
from maglev_fmi import pin_slave_module


class ShaftPlantVoltage(ShaftPlantBase):
    """Levitated rotating shaft with coil flux dynamics (paper eqs. 1-4, 31-33), voltages in."""

    description = ("Electromagnetically levitated rotating shaft on five magnet pairs, coil "
                   "voltages in, flux linkages as states (von Loewis, Rudolph, Woittennek, eqs. 1-4, 31-33)")
    mode = "voltage"
    coil_input = ("u", "V", "voltage")

    def _declare_extra_outputs(self) -> None:
        for c in COILS:
            self.declare(f"i_{c}", "output", "A", f"measured current of coil {c}, from eq. (32)", 0.0)

    def _update_extra_outputs(self) -> None:
        assert self.sim is not None
        for c, i in zip(COILS, self.sim.measured_currents().tolist()):
            setattr(self, f"i_{c}", i)


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
