"""Stand-in for a vendor's plant FMU (FMI 3.0, built with pythonfmu3 by the interop tests).

It shares none of our variable names and few of our units, as a real vendor model would:
positions in micrometres with the vertical axis pointing *down* and sensor zero points
offset from the bearing centre, coil currents in milliamperes, torque in mN.m, speed in rpm,
angle in degrees.  The physics is the project's one shaft model (:mod:`maglev_shaft`, through
:class:`maglev_plant.simulator.ShaftSimulator`); this file only converts units.

Vendor conventions (``ours`` = the project's SI quantities of docs/design.md section 8):

* ``gap_{A,B}_vert_um = VERT_ZERO_UM - 1e6 * Y_m{v,h}``  (down positive, zero 250 um above)
* ``gap_{A,B}_horiz_um = HORIZ_ZERO_UM + 1e6 * Z_m{v,h}``
* ``axial_um = 1e6 * X``, ``centre_vert_um = -1e6 * Y``, ``centre_horiz_um = 1e6 * Z``
* ``speed_rpm = omega * 60 / (2 pi)``, ``angle_deg = phi * 180 / pi``
* coil ``coil_<bearing>_<side>_mA = 1000 * i_<c>``, ``torque_mNm = 1000 * D_phi``
* parameters ``init_centre_vert_um`` (down positive), ``init_speed_rpm``
"""
import math

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability, Unit

from maglev_plant.simulator import InitialState, PlantInputs, ShaftSimulator
from maglev_shaft import COILS, N_Q, BackupBearings, ShaftParameters

VERT_ZERO_UM = 250.0
HORIZ_ZERO_UM = 100.0
RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
DEG = math.pi / 180.0

#: vendor coil input names, by our coil names (bearing A = plane v, B = plane h)
COIL_NAMES = {
    "x_p": "coil_axial_front_mA", "x_n": "coil_axial_rear_mA",
    "vy_p": "coil_A_upper_mA", "vy_n": "coil_A_lower_mA",
    "hy_p": "coil_B_upper_mA", "hy_n": "coil_B_lower_mA",
    "vz_p": "coil_A_left_mA", "vz_n": "coil_A_right_mA",
    "hz_p": "coil_B_left_mA", "hz_n": "coil_B_right_mA",
}
OUTPUTS = (
    ("axial_um", "um"), ("gap_A_vert_um", "um"), ("gap_B_vert_um", "um"),
    ("gap_A_horiz_um", "um"), ("gap_B_horiz_um", "um"), ("speed_rpm", "rpm"),
    ("angle_deg", "deg"), ("centre_vert_um", "um"), ("centre_horiz_um", "um"),
)


class AcmeShaftPlant(Fmi3Slave):
    """ACME levitated spindle, current-controlled (stand-in vendor model)."""

    author = "ACME Spindles (test stand-in)"
    description = "Levitated spindle on magnetic bearings A and B; micrometres, milliamperes, rpm"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.register_units([Unit("um", m=1, factor=1e-6), Unit("mA", A=1, factor=1e-3),
                             Unit("mN.m", kg=1, m=2, s=-2, factor=1e-3),
                             Unit("rpm", rad=1, s=-1, factor=RPM), Unit("deg", rad=1, factor=DEG)])
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.init_centre_vert_um = 0.0
        self.init_speed_rpm = 0.0
        for name in ("init_centre_vert_um", "init_speed_rpm"):
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed, start=0.0,
                                           unit="um" if name.endswith("um") else "rpm"))
        for name in COIL_NAMES.values():
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.input, start=0.0, unit="mA"))
        self.torque_mNm = 0.0
        self.register_variable(Float64("torque_mNm", causality=Fmi3Causality.input, start=0.0, unit="mN.m"))
        for name, unit in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.output, unit=unit))
        self.sim: ShaftSimulator | None = None
        self.inputs = PlantInputs()

    def exit_initialization_mode(self):
        q, v = np.zeros(N_Q), np.zeros(N_Q)
        q[1] = -self.init_centre_vert_um * 1e-6
        v[5] = self.init_speed_rpm * RPM
        self.sim = ShaftSimulator(ShaftParameters(), BackupBearings(), mode="current",
                                  initial=InitialState(q=q, v=v))
        self._publish()

    def do_step(self, current_time, step_size):
        self.inputs.coil = np.array([getattr(self, COIL_NAMES[c]) * 1e-3 for c in COILS])
        self.inputs.D_phi = self.torque_mNm * 1e-3
        assert self.sim is not None                      # built in exit_initialization_mode
        self.sim.step(step_size, self.inputs)
        self.time = current_time + step_size
        self._publish()
        return True

    def _publish(self):
        sim = self.sim
        assert sim is not None
        q = sim.q
        y_mv, y_mh, z_mv, z_mh = (float(s) for s in sim.model.sensor_outputs(q))
        self.axial_um = 1e6 * float(q[0])
        self.gap_A_vert_um = VERT_ZERO_UM - 1e6 * y_mv
        self.gap_B_vert_um = VERT_ZERO_UM - 1e6 * y_mh
        self.gap_A_horiz_um = HORIZ_ZERO_UM + 1e6 * z_mv
        self.gap_B_horiz_um = HORIZ_ZERO_UM + 1e6 * z_mh
        self.speed_rpm = float(sim.v[5]) / RPM
        self.angle_deg = float(q[5]) / DEG
        self.centre_vert_um = -1e6 * float(q[1])
        self.centre_horiz_um = 1e6 * float(q[2])
