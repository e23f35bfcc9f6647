"""Controller parameters (name, default, unit, description) and the builder of the controller.

One table serves the FMU adapters (one FMI parameter per entry) and the in-process loop of
the benchmark, so both are configured identically.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from maglev_shaft import COILS, PARAMETER_SPECS, ParameterError, ShaftModel, ShaftParameters

from .controller import ControllerSettings, DiscreteFlatnessController
from .pid import PidController, PidSettings
from .trajectory import FLAT_OUTPUTS, Reference, TrajectoryError
from .voltage import VoltageFlatnessController, VoltageSettings

__all__ = ["ControllerParameter", "build_controller", "check_air_gaps", "controller_parameters"]


@dataclass(frozen=True)
class ControllerParameter:
    """One FMU parameter of a controller."""

    name: str
    default: Any
    unit: str | None
    description: str
    kind: str = "Real"
    variability: str = "fixed"
    #: ``kind="Enumeration"``: the type name and the items ``(name, description)``, values 0, 1, ...
    enumeration: tuple[str, tuple[tuple[str, str], ...]] | None = None


_COMMON = (
    ControllerParameter("Ta", 1.0e-3, "s", "sampling period Ta; the communication step must be Ta/N"),
    ControllerParameter("n_sub", 11, None, "number n of sub-samples tau_i = i Ta/(n-1) of the mean-value "
                        "discretization (10), (11), (30)", "Integer"),
    ControllerParameter("discretization", 0, None, "discretization of the law: mean_value (0) = mean-value "
                        "(10)-(12), quasi_continuous (1) = U_k = u(t_k); tunable", "Enumeration", "tunable",
                        ("Discretization", (("mean_value", "mean-value discretization (10)-(12)"),
                                            ("quasi_continuous", "quasi-continuous: U_k = u(t_k)")))),
    ControllerParameter("nu_reading", 0, None, "observer input nu of (30), section 5.3: 0 = mean accelerations "
                        "that the applied (clipped) inputs produce at the predicted positions on the sub-samples, "
                        "1 = mean of the law's own auxiliary accelerations (6) a(t_k + tau_i) (quasi-continuous: "
                        "a(t_k)), less beta when it is fed back", "Integer"),
    ControllerParameter("s0", 500.0, "rad/s", "double pole -s0 of the tracking error dynamics (7): k0 = s0^2, k1 = 2 s0"),
    ControllerParameter("s_obs", 1250.0, "rad/s", "observer poles z = exp(-s_obs Ta) of the discrete observers (section 5.3)"),
    ControllerParameter("i_max", 8.0, "A", "coil current limit; larger currents are clipped and counted"),
    ControllerParameter("beta_feedback", True, None, "feed the estimated constant disturbance accelerations beta "
                        "back (section 5.2)", "Boolean"),
    ControllerParameter("trajectory", "{}", None, "reference trajectory of the flat output as JSON (see "
                        "maglev_control.trajectory): keys X, Y, Z, psi, theta ({initial, moves: [{start, duration, "
                        "to}]}), ellipse {t_star, r_y, r_z, Omega, start}, spin {omega0, phi0}", "String"),
    ControllerParameter("levitation", True, None, "tunable: levitation on; off = all coil inputs zero (the "
                        "observer keeps running)", "Boolean", "tunable"),
)
_VOLTAGE = (
    ControllerParameter("u_max", 300.0, "V", "coil voltage limit (symmetric); larger voltages are clipped and counted"),
    ControllerParameter("bias_current", 1.0, "A", "bias current of the smooth allocation at zero force (replaces "
                        "(8) near F = 0)"),
    ControllerParameter("flux_prediction", 0, None, "0 = exact solution of the flux ODE (33) over the period, "
                        "1 = the paper's (34)/(35) with V Ta", "Integer"),
    ControllerParameter("end_state", 0, None, "state at the end of the period where the law is evaluated: 0 = "
                        "predicted by the observer model under the applied voltage, 1 = by the error dynamics (12), "
                        "the paper's literal reading", "Integer"),
)

_PID = (
    ControllerParameter("i0", 2.25, "A", "bias current of every coil: coil currents i0 +- di per pair (PID only)"),
    ControllerParameter("s_d", 5000.0, "rad/s", "pole of the PID's derivative filter, a = exp(-s_d Ta)"),
    ControllerParameter("feedforward", True, None, "add the reference's acceleration through the linearized "
                        "force law (off: the plain PID on the tracking error alone)", "Boolean"),
)
#: what the common parameters mean for the PID controller (same names, so scenarios swap it in)
_PID_MEANING = {
    "n_sub": "not used by the PID (accepted so that a scenario of ShaftControllerCurrent runs unchanged)",
    "discretization": "not used by the PID (accepted so that a scenario of ShaftControllerCurrent runs unchanged)",
    "s0": "rate of the PID's pole placement: triple pole exp(-s0 Ta) per bearing loop where the delayed loop "
          "allows it, else the largest rate below s0 that it does",
    "s_obs": "not used by the PID (it has no observer; the derivative filter is s_d)",
    "nu_reading": "not used by the PID (it has no observer; accepted so that a scenario of "
                  "ShaftControllerCurrent runs unchanged)",
    "beta_feedback": "integral action of the PID loops (the PID's counterpart of the disturbance estimation)",
}
KINDS = ("current", "voltage", "pid")


def controller_parameters(kind: str) -> tuple[ControllerParameter, ...]:
    """All parameters of the ``"current"``, ``"voltage"`` or ``"pid"`` controller, in FMU order:
    the controller's own copy of the model parameters, then its settings."""
    if kind not in KINDS:
        raise ParameterError(f"unknown controller kind {kind!r}; known: {', '.join(KINDS)}")
    model = tuple(ControllerParameter(s.name, s.default, s.unit, "controller model: " + s.description)
                  for s in PARAMETER_SPECS)
    if kind == "pid":
        common = tuple(replace(p, description=_PID_MEANING.get(p.name, p.description)) for p in _COMMON)
        return model + common + _PID
    return model + _COMMON + (_VOLTAGE if kind == "voltage" else ())


def check_air_gaps(reference: Reference, model: ShaftModel) -> None:
    """Refuse a trajectory that closes an air gap of the model, eq. (2)-(3).

    A reference with ``sigma_c - s_c <= 0`` at some coil ``c`` (``s = S q``) asks the shaft
    to pass through a magnet: the force law (2) is singular there and the backup bearings
    (inside the air gaps) stop the shaft before.  Leaving the smaller backup clearance is not
    refused here (the controller does not know the bearings; a touchdown may be the point of
    a scenario): the orchestrator warns of it (``orchestrator/clearance.py``) and the run's
    status reports the touchdown.

    Raises
    ------
    TrajectoryError
        One line naming the coordinate that moves the shaft out, the coil and the first time.
    """
    S = model.S[:, :5]
    hit = reference.first_exit(lambda r: model.sigma - r[:, :5] @ S.T)
    if hit is None:
        return
    t, coil = hit
    q = reference.evaluate(np.array([t]))[0][0, :5]
    axis = int(np.argmax(np.abs(S[coil] * q)))
    raise TrajectoryError(
        f"trajectory: {FLAT_OUTPUTS[axis]} = {q[axis]:.6g} leaves the air gap of coil "
        f"{COILS[coil]} (sigma_{COILS[coil]} = {model.sigma[coil]:.6g} m) first at t = {t:.6g} s; "
        "the shaft cannot follow it (keep the trajectory inside the backup-bearing clearance)")


def build_controller(values: Mapping[str, Any], kind: str) -> DiscreteFlatnessController | PidController:
    """The controller for parameter ``values`` (defaults for missing names).

    Raises
    ------
    ParameterError, TrajectoryError
        For unknown names or impossible values.
    """
    specs = {p.name: p for p in controller_parameters(kind)}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ParameterError(f"unknown controller parameter(s): {', '.join(unknown)}")
    v = {name: values.get(name, p.default) for name, p in specs.items()}
    model = ShaftModel(ShaftParameters.from_flat({s.name: v[s.name] for s in PARAMETER_SPECS}))
    settings = ControllerSettings(Ta=float(v["Ta"]), n_sub=int(v["n_sub"]), s0=float(v["s0"]),
                                  s_obs=float(v["s_obs"]), i_max=float(v["i_max"]),
                                  beta_feedback=bool(v["beta_feedback"]),
                                  discretization=int(v["discretization"]),
                                  nu_reading=int(v["nu_reading"]))
    reference = Reference(str(v["trajectory"]))
    check_air_gaps(reference, model)
    if kind == "pid":
        pid = PidController(model, reference, settings, PidSettings(
            i0=float(v["i0"]), s_d=float(v["s_d"]), feedforward=bool(v["feedforward"])))
        pid.enabled = bool(v["levitation"])
        return pid
    if kind == "voltage":
        ctl: DiscreteFlatnessController = VoltageFlatnessController(model, reference, settings, VoltageSettings(
            u_max=float(v["u_max"]), bias_current=float(v["bias_current"]),
            flux_prediction=int(v["flux_prediction"]), end_state=int(v["end_state"])))
    else:
        ctl = DiscreteFlatnessController(model, reference, settings)
    ctl.enabled = bool(v["levitation"])
    return ctl
