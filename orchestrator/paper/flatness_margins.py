"""Closed-form sensitivity of the flatness-based current controller's sampled loop at hover, the
check of ``orchestrate margins`` (docs/design.md section 11).

The loop, linearized at hover (centre, spin ``omega``):

* **plant** (:func:`linearized_plant`): the model's equations (1)-(3) at the hover currents of (8),
  differentiated by central differences in the state ``x = (q, q')`` of ``X, Y, Z, psi, theta``
  (the gap terms of the loaded coils, the moment arms, the gyroscopic terms at ``omega``), with the
  five pair forces as input at the centre gaps: with the force-linearizing allocation (8) the
  input is force, and the pair force of the coils' currents is ``v + (2 F_c0/sigma) s`` per coil,
  ``v`` the force the currents make at the centre gaps.  Outputs: the five sensors (4).
* **controller** (:func:`linearized_controller`): one sample of
  :class:`~maglev_control.controller.DiscreteFlatnessController` -- observers (section 5.3),
  prediction (12), law (6), (5), allocation (8) and the mean (11) -- differentiated by central
  differences at the hover equilibrium in its dynamic state (the observers' ``x`` and the
  observer input ``nu`` of the applied period), the sensors and the excitation; outputs the
  force ``v`` of the new currents at the centre gaps, ``F_ctl`` and ``F_cmd``.  This is the
  controller's own code, linearized, not an identification from the FMU's responses.
* the loop closes with one period of delay (:func:`orchestrator.paper.margins.closed_loop_response`).

The allocation (8) is not differentiable at zero force: the mean (11) of currents of forces
of both signs makes the mean-value discretization nonlinear at the unloaded pairs (``vz``,
``hz``, ``x`` at hover); there the closed form holds for the quasi-continuous discretization
only (one sub-sample: the allocation is exact).

The voltage controller (section 6; :func:`voltage_sensitivity`) is checked the same way: the
loop is settled at hover on the model's voltage-controlled shaft (flux linkages (33) as states),
the plant is linearized there with the ten coil voltages as input and the sensors and coil
currents as outputs (:func:`linearized_voltage_plant`), the controller's sample in its
observers, observer input, remembered voltages and predicted positions
(:func:`linearized_voltage_controller`); the smooth split is differentiable, so every axis is
checked.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .margins import AXES, closed_loop_response

__all__ = ["central_jacobian", "flatness_sensitivity", "linearized_controller", "linearized_plant",
           "linearized_voltage_controller", "linearized_voltage_plant", "voltage_sensitivity"]

FloatArray = NDArray[np.float64]


def central_jacobian(fun: Callable[[FloatArray], FloatArray], x0: FloatArray, steps: FloatArray) -> FloatArray:
    """``d fun/d x`` at ``x0`` by central differences with the step ``steps[n]`` in coordinate ``n``."""
    cols = []
    for n, h in enumerate(steps):
        d = np.zeros(len(x0))
        d[n] = h
        cols.append((fun(x0 + d) - fun(x0 - d)) / (2.0 * h))
    return np.stack(cols, axis=1)


def _controller(values: Mapping[str, Any], omega: float, mode: str = "current") -> Any:
    from maglev_control.builder import build_controller

    v = dict(values)
    v["trajectory"] = json.dumps({"spin": {"omega0": float(omega)}})
    return build_controller(v, mode)


def linearized_plant(model: Any, omega: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, C)`` of the current-controlled shaft at hover (module docstring): ``x`` of 10,
    input the five pair forces at the centre gaps [N] (:data:`maglev_shaft.PAIRS` order),
    output ``(X, Y_mv, Y_mh, Z_mv, Z_mh)`` [m]."""
    i_hover = model.hover_currents()
    sigma = np.asarray(model.sigma, dtype=float)

    def acc(z: FloatArray) -> FloatArray:
        q6 = np.append(z[:5], 0.0)
        v6 = np.append(z[5:10], omega)
        F = model.pair_forces(model.coil_forces(i_hover, model.air_gaps(q6))) + z[10:]
        return model.accelerations(q6, v6, F, 0.0)[:5]

    steps = np.concatenate((np.full(5, 1e-4 * float(np.min(sigma))), np.full(5, 1e-4), np.full(5, 1e-3)))
    J = central_jacobian(acc, np.zeros(15), steps)           # (5, 15): states, then pair forces
    # x' = (q', acc): the rows of the rates, then the Jacobian's
    A = np.vstack((np.hstack((np.zeros((5, 5)), np.eye(5))), J[:, :10]))
    B = np.vstack((np.zeros((5, 5)), J[:, 10:]))
    unit = np.eye(6)[:5]                                     # q = e_j, j = X, Y, Z, psi, theta
    C = np.hstack((np.column_stack([np.concatenate(([q[0]], model.sensor_outputs(q))) for q in unit]),
                   np.zeros((5, 5))))
    return A, B, C


def linearized_controller(values: Mapping[str, Any], omega: float
                          ) -> tuple[tuple[FloatArray, FloatArray, FloatArray, FloatArray], float]:
    """The controller's sample linearized at hover (module docstring).

    Returns
    -------
    (Ac, Bc, Cc, Dc), Ta
        Inputs ``(X, Y_mv, Y_mh, Z_mv, Z_mh, exc_x, exc_vy, exc_hy, exc_vz, exc_hz)``; outputs
        ``(v (5), F_ctl (5), F_cmd (5))`` in :data:`maglev_shaft.PAIRS` order; state the
        observers' ``x`` (real and imaginary parts) and ``nu``.
    """
    from maglev_control.controller import Measurement
    from maglev_control.estimation import STATE
    from maglev_control.observer import OBSERVER

    ctl = _controller(values, omega)
    Ta = float(ctl.settings.Ta)
    model = ctl.model
    k, sigma = np.asarray(model.k, dtype=float), np.asarray(model.sigma, dtype=float)
    ox = OBSERVER.slice("x")
    nus = STATE.slice("nu")
    ctl.initialize(0.0)
    n_settle = 20
    for i in range(n_settle):
        ctl.step(i * Ta, Measurement(0.0, 0.0, 0.0, 0.0, 0.0, omega, omega * i * Ta))
    t = n_settle * Ta
    state0, obs0 = ctl.state.copy(), ctl.obs.copy()
    n_obs = ctl.obs[:, ox].size

    def sample(z: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        ctl.state[:] = state0
        ctl.obs[:] = obs0
        ctl.obs[:, ox] = (z[:n_obs] + 1j * z[n_obs:2 * n_obs]).reshape(3, -1)
        ctl.state[nus] = z[2 * n_obs:]
        ctl.excitation = u[5:]
        X, Y_mv, Y_mh, Z_mv, Z_mh = (float(x) for x in u[:5])
        out = ctl.step(t, Measurement(X, Y_mv, Y_mh, Z_mv, Z_mh, omega, omega * t))
        x = ctl.obs[:, ox].ravel()
        z2 = np.concatenate((x.real, x.imag, ctl.state[nus]))
        i = np.asarray(out.coil, dtype=float)
        v = k[0::2] * i[0::2] ** 2 / sigma[0::2] ** 2 - k[1::2] * i[1::2] ** 2 / sigma[1::2] ** 2
        F_ctl = np.asarray(out.F_ctl, dtype=float)
        return z2, np.concatenate((v, F_ctl, F_ctl + u[5:]))

    x0 = obs0[:, ox].ravel()
    z0 = np.concatenate((x0.real, x0.imag, state0[nus]))
    u0 = np.zeros(10)
    zs0, _ = sample(z0, u0)
    if np.max(np.abs(zs0 - z0)) > 1e-9 * max(1.0, float(np.max(np.abs(z0)))):
        raise RuntimeError("the controller is not at its hover equilibrium after the settling samples")
    # steps: positions 1e-9 m (rad), rates 1e-6, accelerations 1e-3; sensors 1e-9 m, forces 1e-3 N
    per = np.array([1e-9, 1e-6, 1e-3])
    hz = np.concatenate((np.tile(per, 3), np.tile(per, 3), np.full(5, 1e-3)))
    hu = np.concatenate((np.full(5, 1e-9), np.full(5, 1e-3)))
    nz = len(z0)
    Jz = central_jacobian(lambda z: np.concatenate(sample(z, u0)), z0, hz)     # (state', outputs) by state
    Ju = central_jacobian(lambda u: np.concatenate(sample(z0, u)), u0, hu)     # ... by (sensors, excitation)
    return (Jz[:nz], Ju[:nz], Jz[nz:], Ju[nz:]), Ta


def _axis_sensitivities(H: NDArray[np.complex128], axes: Sequence[str]) -> dict[str, NDArray[np.complex128]]:
    """``S = F_cmd/(F_cmd - F_ctl)`` per axis from the closed loop's response ``H`` from the five
    excitations to ``(F_ctl (5), F_cmd (5))`` (:data:`maglev_shaft.PAIRS` order)."""
    from maglev_shaft import PAIRS

    out = {}
    for ax in axes:
        j = PAIRS.index(ax)
        cmd, ctl = H[:, 5 + j, j], H[:, j, j]
        out[ax] = cmd / (cmd - ctl)
    return out


def flatness_sensitivity(values: Mapping[str, Any], omega: float, f: Sequence[float] | FloatArray,
                         axes: Sequence[str] = AXES) -> dict[str, NDArray[np.complex128]]:
    """Closed-form ``S(f)`` per bearing axis of the current controller with parameters ``values``
    (its FMU parameters; defaults for missing ones) on the model's plant at hover and spin
    ``omega`` (module docstring): ``S = F_cmd/(F_cmd - F_ctl)`` of the axis' excitation, all
    other loops closed."""
    (Ac, Bc, Cc, Dc), Ta = linearized_controller(values, omega)
    model = _controller(values, omega).model
    A, B, C = linearized_plant(model, omega)
    return _axis_sensitivities(closed_loop_response((A, B, C), (Ac, Bc, Cc, Dc), Ta, f, n_y=5, n_u=5, delay=1),
                               axes)


# ----------------------------------------------------------------------------- voltage control
def _voltage_plant(model: Any, omega: float) -> tuple[Callable[[FloatArray, FloatArray], FloatArray],
                                                       Callable[[FloatArray], FloatArray]]:
    """``(rates(x, u), outputs(x))`` of the voltage-controlled shaft, the model's (1), (3), (32),
    (33) in the state ``x = (q, q', Psi)`` (5 + 5 + 10; spin ``omega``, ``phi`` left out) with
    the coil voltages ``u``; outputs the five sensors (4) and the ten coil currents (32)."""

    def rates(x: FloatArray, u: FloatArray) -> FloatArray:
        q6, v6 = np.append(x[:5], 0.0), np.append(x[5:10], omega)
        psi = x[10:20]
        F = model.pair_forces(model.coil_forces_from_flux(psi))
        return np.concatenate((x[5:10], model.accelerations(q6, v6, F, 0.0)[:5],
                               model.flux_rate(psi, u, model.air_gaps(q6))))

    def outputs(x: FloatArray) -> FloatArray:
        q6 = np.append(x[:5], 0.0)
        i = model.current_from_flux(x[10:20], model.air_gaps(q6))
        return np.concatenate(([q6[0]], model.sensor_outputs(q6), i))

    return rates, outputs


def linearized_voltage_plant(model: Any, x0: FloatArray, u0: FloatArray, omega: float
                             ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, C)`` of the voltage-controlled shaft (:func:`_voltage_plant`) by central
    differences at the state ``x0`` and the voltages ``u0`` (hover:
    :func:`linearized_voltage_controller` settles both): ``x`` of 20, the ten coil voltages [V]
    as input, the five sensors [m] and ten currents [A] as outputs."""
    rates, outputs = _voltage_plant(model, omega)
    x0, u0 = np.asarray(x0, dtype=float), np.asarray(u0, dtype=float)
    h_q = 1e-4 * float(np.min(np.asarray(model.sigma, dtype=float)))
    h_psi = 1e-4 * float(np.max(np.abs(x0[10:20])))
    hx = np.concatenate((np.full(5, h_q), np.full(5, 1e-4), np.full(10, h_psi)))
    A = central_jacobian(lambda x: rates(x, u0), x0, hx)
    B = central_jacobian(lambda u: rates(x0, u), u0, np.full(10, 1e-3))
    C = central_jacobian(outputs, x0, hx)
    return A, B, C


def _measurement(y: FloatArray, omega: float, phi: float) -> Any:
    """The voltage controller's measurement of the plant outputs ``y`` (:func:`_voltage_plant`)."""
    from maglev_control.controller import Measurement

    return Measurement(float(y[0]), float(y[1]), float(y[2]), float(y[3]), float(y[4]), omega, phi,
                       np.array(y[5:15], dtype=float))


def _rk4_period(rates: Callable[[FloatArray, FloatArray], FloatArray], x: FloatArray, u: FloatArray,
                Ta: float, n: int = 20) -> FloatArray:
    h = Ta / n
    for _ in range(n):
        k1 = rates(x, u)
        k2 = rates(x + 0.5 * h * k1, u)
        k3 = rates(x + 0.5 * h * k2, u)
        k4 = rates(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def linearized_voltage_controller(values: Mapping[str, Any], omega: float = 0.0
                                  ) -> tuple[tuple[FloatArray, FloatArray, FloatArray, FloatArray], float,
                                             FloatArray, FloatArray]:
    """The voltage controller's sample (section 6) linearized at hover by central differences.

    The loop is first settled at hover: the controller on the model's voltage-controlled shaft
    (:func:`_voltage_plant`, integrated over each period by RK4 under the held voltages) from
    the centre at rest and zero flux, 0.2 s.  Dynamic state of the sample: the observers' ``x``
    (real and imaginary parts), the observer input ``nu``, the applied voltages as the
    controller remembers them and the positions it predicted over the applied period (the flux
    map's grid, whose ``A, B`` follow from them).  Inputs ``(X, Y_mv, Y_mh, Z_mv, Z_mh, i (10),
    exc (5))``; outputs ``(V (10), F_ctl (5), F_cmd (5))``.

    Returns
    -------
    (Ac, Bc, Cc, Dc), Ta, x0, u0
        The linear sample, the sampling period, the plant's hover state ``(q, q', Psi)`` and
        its holding voltages.
    """
    from maglev_control.estimation import STATE
    from maglev_control.observer import OBSERVER
    from maglev_control.voltage_law import GRID, flux_map

    ctl = _controller(values, omega, "voltage")
    Ta = float(ctl.settings.Ta)
    ox, nus, us = OBSERVER.slice("x"), STATE.slice("nu"), STATE.slice("U")
    gq = GRID.slice("q")
    n_sub = ctl.grid.shape[0]
    rates, outputs = _voltage_plant(ctl.model, omega)
    x = np.zeros(20)
    U = np.asarray(ctl.initialize(0.0).coil, dtype=float).copy()
    n_settle = int(round(0.2 / Ta))
    for k in range(n_settle):
        y = outputs(x)
        out = ctl.step(k * Ta, _measurement(y, omega, omega * k * Ta))
        x = _rk4_period(rates, x, U, Ta)
        U = np.asarray(out.coil, dtype=float).copy()
    t = n_settle * Ta
    x0, u0, y0 = x, U, outputs(x)
    state0, obs0, grid0 = ctl.state.copy(), ctl.obs.copy(), ctl.grid.copy()
    n_obs = ctl.obs[:, ox].size

    def pack() -> FloatArray:
        x = ctl.obs[:, ox].ravel()
        return np.concatenate((x.real, x.imag, ctl.state[nus], ctl.state[us], ctl.grid[:, gq][:, :5].ravel()))

    def sample(z: FloatArray, u: FloatArray) -> FloatArray:
        ctl.state[:] = state0
        ctl.obs[:] = obs0
        ctl.grid[:] = grid0
        ctl.obs[:, ox] = (z[:n_obs] + 1j * z[n_obs:2 * n_obs]).reshape(3, -1)
        o = 2 * n_obs
        ctl.state[nus] = z[o:o + 5]
        ctl.state[us] = z[o + 5:o + 15]
        q = ctl.grid[:, gq].copy()
        q[:, :5] = z[o + 15:].reshape(n_sub, 5)
        ctl.grid[:, gq] = q
        flux_map(ctl.packed, ctl.law, ctl.sub, ctl.grid)
        ctl.excitation = u[15:]
        yk = y0 + u[:15]
        out = ctl.step(t, _measurement(yk, omega, omega * t))
        F_ctl = np.asarray(out.F_ctl, dtype=float)
        return np.concatenate((pack(), np.asarray(out.coil, dtype=float), F_ctl, F_ctl + u[15:]))

    ctl.state[:], ctl.obs[:], ctl.grid[:] = state0, obs0, grid0
    z0 = pack()
    w0 = np.zeros(20)
    nz = len(z0)
    r0 = sample(z0, w0)
    if np.max(np.abs(r0[:nz] - z0)) > 1e-8 * max(1.0, float(np.max(np.abs(z0)))):
        d = np.abs(r0[:nz] - z0)
        raise RuntimeError("the voltage controller is not at its hover equilibrium after the settling samples "
                           f"(largest change {float(d.max()):.3g} at state {int(d.argmax())} of {nz})")
    # steps: observer positions 1e-9 m (rad), rates 1e-6, accelerations 1e-3; nu 1e-3; voltages
    # 1e-3 V; predicted positions 1e-9 m; sensors 1e-9 m, currents 1e-6 A, forces 1e-3 N
    per = np.array([1e-9, 1e-6, 1e-3])
    hz = np.concatenate((np.tile(per, 2 * n_obs // len(per)), np.full(5, 1e-3), np.full(10, 1e-3),
                         np.full(5 * n_sub, 1e-9)))
    hu = np.concatenate((np.full(5, 1e-9), np.full(10, 1e-6), np.full(5, 1e-3)))
    Jz = central_jacobian(lambda z: sample(z, w0), z0, hz)
    Ju = central_jacobian(lambda u: sample(z0, u), w0, hu)
    return (Jz[:nz], Ju[:nz], Jz[nz:], Ju[nz:]), Ta, x0, u0


def voltage_sensitivity(values: Mapping[str, Any], omega: float, f: Sequence[float] | FloatArray,
                        axes: Sequence[str] = AXES) -> dict[str, NDArray[np.complex128]]:
    """Closed-form ``S(f)`` per bearing axis of the voltage controller with parameters ``values``
    on the model's voltage-controlled plant at hover (:func:`linearized_voltage_plant`,
    :func:`linearized_voltage_controller`, one period of delay): ``S = F_cmd/(F_cmd - F_ctl)``
    of the axis' excitation, all other loops closed."""
    (Ac, Bc, Cc, Dc), Ta, x0, u0 = linearized_voltage_controller(values, omega)
    model = _controller(values, omega, "voltage").model
    A, B, C = linearized_voltage_plant(model, x0, u0, omega)
    return _axis_sensitivities(closed_loop_response((A, B, C), (Ac, Bc, Cc, Dc), Ta, f, n_y=15, n_u=10, delay=1),
                               axes)
