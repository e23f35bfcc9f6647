"""The in-process closed loops with the synchronous terms of tests/controller/test_unbalance.py
and test_two_sided.py, which also run them as Python (``MAGLEV_JIT=0``) in a subprocess in
their tests of the compiled and uncompiled paths."""
from __future__ import annotations

import json
from typing import Any

import numpy as np

from maglev_control import Measurement
from maglev_control.builder import build_controller
from maglev_plant import PlantInputs
from maglev_plant.builder import build_plant


def _start(plant: dict[str, Any], ctl: dict[str, Any], mode: str) -> tuple[Any, Any, Any, Any]:
    """Plant, sensors, controller and the controller's first output of one loop."""
    sim, sensors = build_plant(plant, mode)
    c = build_controller(ctl, mode)
    return sim, sensors, c, c.initialize(0.0)


# ----------------------------------------------------------------------------- test_unbalance
ORBIT = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0}, "spin": {"omega0": 500.0}}
HOLD = {"spin": {"omega0": 500.0}}


def loop(traj, e, harmonic=0, T=0.07, omega=500.0, mode="current", ctl=None, switches=()):
    """In-process loop at the communication step Ta (docs/design.md section 7); rows at the
    samples: time, v-plane sensors, reference, bearing force, spin angle, peak current, d."""
    sim, sensors, c, out = _start({"omega_0": omega, "unbalance_e": e},
                                  {"trajectory": json.dumps(traj), "harmonic": harmonic, **(ctl or {})}, mode)
    Ta, model, U, D = c.settings.Ta, sim.model, out.coil, out.D_phi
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


def unbalance_short_loops() -> list[list[list[float]]]:
    return [loop(ORBIT, 5e-6, harmonic=h, T=0.03, mode=mode, ctl=VOLT if mode == "voltage" else None).tolist()
            for mode in ("current", "voltage") for h in (1, 2)]


# ----------------------------------------------------------------------------- test_two_sided
W1000 = 1000.0
ORBIT_1000 = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": W1000}, "spin": {"omega0": W1000}}
ALL_ON = {"harmonic": 1, "harmonic_backward": 1, "sync_precomp": 2, "force_mean": 1}


def fine_loop(traj, e, omega, ctl=None, plant=None, T=0.1, N=10):
    """In-process loop recorded at Ta/N as the scenarios record (the controller samples at Ta,
    the plant holds its inputs over each communication step): rows of time, v-plane sensors (with
    runout), reference, bearing force at the true position, angle."""
    sim, sensors, c, out = _start({"omega_0": omega, "unbalance_e": e, **(plant or {})},
                                  {"trajectory": json.dumps(traj), **(ctl or {})}, "current")
    Ta, model, U, D = c.settings.Ta, sim.model, out.coil, out.D_phi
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


#: 2 um of 1x runout on every radial sensor, mixed phases (forward, backward whirl and tilt)
RUNOUT = {**{f"runout1_{s}": 2e-6 for s in ("Y_mv", "Y_mh", "Z_mv", "Z_mh")},
          "runout1_phase_Y_mv": 0.3, "runout1_phase_Y_mh": 1.9, "runout1_phase_Z_mv": -0.7,
          "runout1_phase_Z_mh": 2.5}
def two_sided_short_loops() -> list[list[list[float]]]:
    return [fine_loop(ORBIT_1000, 2.5e-6, W1000, ALL_ON, T=0.012, N=1).tolist(),
            fine_loop(HOLD, 5e-6, 500.0, {"harmonic": 2, "harmonic_backward": 1}, RUNOUT, T=0.012, N=1).tolist()]
