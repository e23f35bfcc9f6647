"""FMU slave ``ShaftPlantCurrent``: the shaft driven by ideal current amplifiers."""
from maglev_fmi import pin_slave_module
from maglev_plant.slave import ShaftPlantBase


class ShaftPlantCurrent(ShaftPlantBase):
    """Levitated rotating shaft (paper eqs. 1-4) with the ten coil currents as inputs;
    interface :func:`maglev_plant.interface.plant_declaration` ``("current")``."""

    description = ("Electromagnetically levitated rotating shaft on five magnet pairs, coil "
                   "currents in (von Loewis, Rudolph, Woittennek, eqs. 1-4)")
    mode = "current"


pin_slave_module(__name__)  # PythonFMU 0.7 reference-count work-around (maglev_fmi)
