"""Closed loops through every branch of the compiled functions (the current sample with a failed
sensor and levitation off, the voltage sample), for tests/model/test_jit.py, which runs them
compiled and, in a subprocess, as Python."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from maglev_control import (
    MEAN_VALUE,
    QUASI_CONTINUOUS,
    ControllerSettings,
    DiscreteFlatnessController,
    Measurement,
    Reference,
)
from maglev_control.voltage import VoltageFlatnessController, VoltageSettings
from maglev_plant import InitialState, PlantInputs, ShaftSimulator
from maglev_shaft import ShaftModel, ShaftParameters

P = ShaftParameters()


M = ShaftModel(P)


ROOT = Path(__file__).resolve().parents[2]


FIG2 = {"Y": {"initial": -1e-4, "moves": [{"start": 0.002, "duration": 0.005, "to": 1e-4},
                                          {"start": 0.012, "duration": 0.005, "to": -1e-4}]},
        "X": {"initial": 0.0, "moves": [{"start": 0.004, "duration": 0.003, "to": 5e-5}]}}


FIG3 = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0},
        "spin": {"omega0": 500.0}}


def current_loop(traj: dict, disc: int, steps: int = 50, nu_reading: int = 0) -> np.ndarray:
    """Closed loop at Ta = 1 ms through every branch of the sample: the first sample, a failed
    sensor at sample 25, levitation off from sample 40 (the shaft falls onto the bearing)."""
    ctl = DiscreteFlatnessController(M, Reference(traj), ControllerSettings(discretization=disc, i_max=6.0,
                                                                            nu_reading=nu_reading))
    spin = traj.get("spin", {}).get("omega0", 0.0)
    sim = ShaftSimulator(P, initial=InitialState(q=np.array([0, -1e-4, 0, 0, 0, 0.0]),
                                                 v=np.array([0, 0, 0, 0, 0, spin], float)))
    out = ctl.initialize(0.0)
    U, D = out.coil, out.D_phi
    rows = []
    for k in range(steps):
        q = sim.q
        s = M.sensor_outputs(q).tolist()
        if k == 25:
            s[1] = float("nan")
        ctl.enabled = k < 40
        nxt = ctl.step(k * 1e-3, Measurement(float(q[0]), *s, omega=float(sim.v[5]), phi=float(q[5])))
        sim.step(1e-3, PlantInputs(coil=U, D_phi=D))
        U, D = nxt.coil, nxt.D_phi
        rows.append(np.concatenate((sim.x, U, [D], nxt.nu, nxt.q_hat, nxt.v_hat, nxt.beta_hat, nxt.ref,
                                    nxt.requested, [ctl.n_saturated, ctl.n_missing, sim.touchdown])))
    return np.array(rows)


def voltage_loop(end_state: int = 0, flux_prediction: int = 0, beta: bool = True, steps: int = 30,
                 nu_reading: int = 0) -> np.ndarray:
    """Voltage loop at Ta = 0.5 ms (Fig. 4's axial move) with a failed sensor at sample 20."""
    traj = {"X": {"initial": 0.0, "moves": [{"start": 0.002, "duration": 0.005, "to": 1e-4}]}}
    ctl = VoltageFlatnessController(M, Reference(traj), ControllerSettings(Ta=5e-4, beta_feedback=beta,
                                                                           nu_reading=nu_reading),
                                    voltage=VoltageSettings(end_state=end_state, flux_prediction=flux_prediction))
    sim = ShaftSimulator(P, mode="voltage")
    U = ctl.initialize(0.0).coil
    rows = []
    for k in range(steps):
        q = sim.q
        s = M.sensor_outputs(q).tolist()
        if k == 20:
            s[2] = float("nan")
        nxt = ctl.step(k * 5e-4, Measurement(float(q[0]), *s, omega=float(sim.v[5]), phi=float(q[5]),
                                             currents=sim.measured_currents()))
        sim.step(5e-4, PlantInputs(coil=U))
        U = nxt.coil
        rows.append(np.concatenate((sim.x, U, nxt.nu, nxt.q_hat, ctl.wanted_currents)))
    return np.array(rows)


#: (kind, trajectory or end_state, discretization or flux_prediction, nu_reading)
_LOOPS: tuple[tuple[str, Any, int, int], ...] = (
          ("current", FIG2, MEAN_VALUE, 0), ("current", FIG3, QUASI_CONTINUOUS, 0), ("current", FIG2, MEAN_VALUE, 1),
          ("voltage", 0, 0, 0), ("voltage", 1, 1, 0), ("voltage", 0, 0, 1))


def run_loops() -> list[list[list[float]]]:
    out = []
    for kind, a, b, nu in _LOOPS:
        rows = current_loop(a, b, nu_reading=nu) if kind == "current" else voltage_loop(a, b, nu_reading=nu)
        out.append(rows.tolist())
    return out
