"""FMU slave ``ShaftPlantVoltage``: the shaft driven by coil voltages (flux linkages as states)."""
from maglev_fmi import pin_slave_module
from maglev_plant.slave import ShaftPlantBase


class ShaftPlantVoltage(ShaftPlantBase):
    """Levitated rotating shaft with coil flux dynamics (paper eqs. 1-4, 31-33), voltages in;
    interface :func:`maglev_plant.interface.plant_declaration` ``("voltage")``."""

    description = ("Electromagnetically levitated rotating shaft on five magnet pairs, coil "
                   "voltages in, flux linkages as states (von Loewis, Rudolph, Woittennek, eqs. 1-4, 31-33)")
    mode = "voltage"


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
