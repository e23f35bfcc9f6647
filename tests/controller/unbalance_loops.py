"""The in-process closed loop of tests/controller/test_unbalance.py, also run as Python
(``MAGLEV_JIT=0``) in a subprocess by its test of the compiled and uncompiled paths."""
from __future__ import annotations

import json

import numpy as np

from maglev_control import Measurement
from maglev_control.builder import build_controller
from maglev_plant import PlantInputs
from maglev_plant.builder import build_plant

ORBIT = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0}, "spin": {"omega0": 500.0}}
HOLD = {"spin": {"omega0": 500.0}}


def loop(traj, e, harmonic=0, T=0.07, omega=500.0, mode="current", ctl=None, switches=()):
    """In-process loop at the communication step Ta (docs/design.md section 7); rows at the
    samples: time, v-plane sensors, reference, bearing force, spin angle, peak current, d."""
    ctl_values = {"trajectory": json.dumps(traj), "harmonic": harmonic, **(ctl or {})}
    sim, sensors = build_plant({"omega_0": omega, "unbalance_e": e}, mode)
    c = build_controller(ctl_values, mode)
    Ta = c.settings.Ta
    model = sim.model
    out = c.initialize(0.0)
    U, D = out.coil, out.D_phi
    rows = []
    for k in range(int(round(T / Ta))):
        for k_switch, m in switches:
            if k == k_switch:
                c.harmonic = m
        q = sim.q.copy()
        s = model.sensor_outputs(q)
        r = c.reference.evaluate(k * Ta)[0]
        cur = sim.measured_currents() if mode == "voltage" else U
        F = model.pair_forces(model.coil_forces(cur, model.air_gaps(q)))
        rows.append([k * Ta, s[0], s[2], r[1], r[2], F[1] + F[2], F[3] + F[4], q[5], np.max(cur),
                     *out.sync_hat])
        y = sensors.measure(np.concatenate(([q[0]], s)))
        out = c.step(k * Ta, Measurement(*y.tolist(), omega=float(sim.v[5]), phi=float(q[5]),
                                         currents=sim.measured_currents() if mode == "voltage" else None))
        sim.step(Ta, PlantInputs(coil=U, D_phi=D))
        U, D = out.coil, out.D_phi
    return np.array(rows)


VOLT = {"Ta": 5e-4, "s0": 600.0, "s_obs": 1500.0, "s_harm": 1500.0}


def short_loops() -> list[list[list[float]]]:
    return [loop(ORBIT, 5e-6, harmonic=h, T=0.03, mode=mode, ctl=VOLT if mode == "voltage" else None).tolist()
            for mode in ("current", "voltage") for h in (1, 2)]
