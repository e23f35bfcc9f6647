"""The in-process closed loops of tests/controller/test_two_sided.py, also run as Python
(``MAGLEV_JIT=0``) in a subprocess by its test of the compiled and uncompiled paths."""
from __future__ import annotations

import json

import numpy as np

from maglev_control import Measurement
from maglev_control.builder import build_controller
from maglev_plant import PlantInputs
from maglev_plant.builder import build_plant

W1000 = 1000.0
ORBIT = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": W1000}, "spin": {"omega0": W1000}}
ALL_ON = {"harmonic": 1, "harmonic_backward": 1, "sync_precomp": 2, "force_mean": 1}


def fine_loop(traj, e, omega, ctl=None, plant=None, T=0.1, N=10):
    """In-process loop recorded at Ta/N as the scenarios record (the controller samples at Ta,
    the plant holds its inputs over each communication step): rows of time, v-plane sensors (with
    runout), reference, bearing force at the true position, angle."""
    sim, sensors = build_plant({"omega_0": omega, "unbalance_e": e, **(plant or {})}, "current")
    c = build_controller({"trajectory": json.dumps(traj), **(ctl or {})}, "current")
    Ta = c.settings.Ta
    model = sim.model
    out = c.initialize(0.0)
    U, D = out.coil, out.D_phi
    rows = []
    for k in range(int(round(T / Ta))):
        y = sensors.measure(np.asarray(sim.sensor_signals()))
        nxt = c.step(k * Ta, Measurement(*y.tolist(), omega=float(sim.v[5]), phi=float(sim.q[5])))
        for j in range(N):
            t = k * Ta + j * Ta / N
            q = sim.q.copy()
            s = sim.sensor_signals()
            r = c.reference.evaluate(t)[0]
            F = model.pair_forces(model.coil_forces(U, model.air_gaps(q)))
            rows.append([t, s[1], s[3], r[1], r[2], F[1] + F[2], F[3] + F[4], q[5]])
            sim.step(Ta / N, PlantInputs(coil=U, D_phi=D))
        out = nxt
        U, D = out.coil, out.D_phi
    return np.array(rows)


HOLD = {"spin": {"omega0": 500.0}}
#: 2 um of 1x runout on every radial sensor, mixed phases (forward, backward whirl and tilt)
RUNOUT = {**{f"runout1_{s}": 2e-6 for s in ("Y_mv", "Y_mh", "Z_mv", "Z_mh")},
          "runout1_phase_Y_mv": 0.3, "runout1_phase_Y_mh": 1.9, "runout1_phase_Z_mv": -0.7,
          "runout1_phase_Z_mh": 2.5}
def short_loops() -> list[list[list[float]]]:
    return [fine_loop(ORBIT, 2.5e-6, W1000, ALL_ON, T=0.012, N=1).tolist(),
            fine_loop(HOLD, 5e-6, 500.0, {"harmonic": 2, "harmonic_backward": 1}, RUNOUT, T=0.012, N=1).tolist()]
