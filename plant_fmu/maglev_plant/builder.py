"""Plant parameters (name, default, unit, description) and the builder of the plant objects.

One table serves the FMU adapter (which declares one FMI parameter per entry) and the
in-process loop of the benchmark (which builds the same objects from a plain dict), so both
are configured identically.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from maglev_shaft import BACKUP_SPECS, COILS, PARAMETER_SPECS, BackupBearings, ParameterError, ShaftParameters

from .sensors import SensorChain
from .simulator import InitialState, PlantEffects, ShaftSimulator

__all__ = ["INITIAL_STATE_SPECS", "PlantParameter", "build_plant", "plant_parameters"]

#: (name, unit, description) of the initial-state parameters, in (q, v) order.
INITIAL_STATE_SPECS: tuple[tuple[str, str, str], ...] = (
    ("X_0", "m", "initial axial position X of the centre of mass G"),
    ("Y_0", "m", "initial position Y of G"),
    ("Z_0", "m", "initial position Z of G"),
    ("psi_0", "rad", "initial tilt angle psi about the y axis"),
    ("theta_0", "rad", "initial tilt angle theta about the z axis"),
    ("phi_0", "rad", "initial spin angle phi about the x axis"),
    ("X_dot_0", "m/s", "initial axial velocity"),
    ("Y_dot_0", "m/s", "initial velocity along y"),
    ("Z_dot_0", "m/s", "initial velocity along z"),
    ("psi_dot_0", "rad/s", "initial tilt rate psi'"),
    ("theta_dot_0", "rad/s", "initial tilt rate theta'"),
    ("omega_0", "rad/s", "initial spin rate omega = phi'"),
)


@dataclass(frozen=True)
class PlantParameter:
    """One FMU parameter of a plant."""

    name: str
    default: Any
    unit: str | None
    description: str
    kind: str = "Real"
    variability: str = "fixed"


def plant_parameters(mode: str) -> tuple[PlantParameter, ...]:
    """All parameters of the ``"current"`` or ``"voltage"`` plant, in FMU order."""
    out = [PlantParameter(s.name, s.default, s.unit, s.description) for s in PARAMETER_SPECS]
    out += [PlantParameter(n, d, u, desc) for n, d, u, desc in BACKUP_SPECS]
    out += [
        PlantParameter("h_max", 1.0e-3, "s", "largest Runge-Kutta sub-step of the plant integration (8th order, fixed step)"),
        PlantParameter("contact_refinement", 10, None, "sub-step refinement factor while a backup bearing is touched", "Integer"),
    ]
    out += [PlantParameter(n, 0.0, u, d) for n, u, d in INITIAL_STATE_SPECS]
    # non-ideal effects of a real rig, all off by default
    out += [
        PlantParameter("unbalance_e", 0.0, "m", "eccentricity of the centre of mass (static unbalance, force m e omega^2 "
                       "rotating with phi); balance grade G = e omega, G2.5 at 500 rad/s: 5 um"),
        PlantParameter("unbalance_angle", 0.0, "rad", "angle of the unbalance relative to phi"),
    ]
    if mode == "current":
        out += [
            PlantParameter("amp_tau", 0.0, "s", "time constant of the first-order current amplifiers (0 = ideal)"),
            PlantParameter("amp_i_max", 0.0, "A", "current limit of the amplifiers, commands clipped to +-amp_i_max (0 = none)"),
        ]
    out += [
        PlantParameter("noise_std", 0.0, "m", "standard deviation of white Gaussian noise on the position sensors X, Y_mv, Y_mh, Z_mv, Z_mh"),
        PlantParameter("noise_seed", 0, None, "seed of the sensor-noise generator (reproducible runs)", "Integer"),
        PlantParameter("quantization", 0.0, "m", "quantization step of the position sensors (0 = none)"),
        PlantParameter("sensor_dropout", 0, None, "tunable: the position sensor that reads NaN (0 = none, 1 = X, "
                       "2 = Y_mv, 3 = Y_mh, 4 = Z_mv, 5 = Z_mh)", "Integer", "tunable"),
    ]
    if mode == "voltage":
        out += [PlantParameter(f"Psi_{c}_0", 0.0, "V.s", f"initial flux linkage of coil {c}, eq. (32)") for c in COILS]
    return tuple(out)


def build_plant(values: Mapping[str, Any], mode: str) -> tuple[ShaftSimulator, SensorChain]:
    """The simulator and the sensor chain for parameter ``values`` (defaults for missing names).

    Raises
    ------
    ParameterError
        For unknown names or impossible values (the message names the parameter).
    """
    specs = {p.name: p for p in plant_parameters(mode)}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ParameterError(f"unknown plant parameter(s): {', '.join(unknown)}")
    v = {name: values.get(name, p.default) for name, p in specs.items()}
    params = ShaftParameters.from_flat({s.name: v[s.name] for s in PARAMETER_SPECS})
    bearings = BackupBearings(**{name: float(v[name]) for name, *_ in BACKUP_SPECS})
    init = [float(v[name]) for name, *_ in INITIAL_STATE_SPECS]
    psi0 = np.array([float(v[f"Psi_{c}_0"]) for c in COILS]) if mode == "voltage" else np.zeros(len(COILS))
    initial = InitialState(q=np.array(init[:6]), v=np.array(init[6:]), psi=psi0)
    effects = PlantEffects(unbalance_e=float(v["unbalance_e"]), unbalance_angle=float(v["unbalance_angle"]),
                           amp_tau=float(v.get("amp_tau", 0.0)), amp_i_max=float(v.get("amp_i_max", 0.0)))
    sensors = SensorChain(float(v["noise_std"]), float(v["quantization"]), int(v["noise_seed"]))
    try:
        sim = ShaftSimulator(params, bearings, mode=mode, initial=initial,  # type: ignore[arg-type]
                             h_max=float(v["h_max"]), contact_refinement=int(v["contact_refinement"]),
                             effects=effects)
    except ParameterError as exc:
        if "initial state" in str(exc):
            raise ParameterError(f"{exc}; check the parameters X_0, Y_0, Z_0, psi_0, theta_0") from exc
        raise
    return sim, sensors
