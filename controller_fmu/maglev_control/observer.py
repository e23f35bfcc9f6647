"""Observers of section 5: complex notation, disturbance-extended models, discrete observer.

Each radial subsystem is written in the complex variables of (13): ``p = Y + jZ`` and
``chi = psi + j theta``; the axial one uses ``X`` (real).  Each is extended by a constant
disturbance acceleration ``beta`` (21), giving the state ``(x, x', beta)`` and the model
(19)/(20)::

    x' = A(phi) x + b a,   A = [[0, 1, 0], [0, phi, 1], [0, 0, 0]],   b = (0, 1, 0)

with ``phi = 0`` for ``X`` and ``p``, and ``phi(t) = j omega(t) Theta1/Theta2`` for ``chi``
(22).  The discrete observer of section 5.3 is

    x_{k+1} = exp(A Ta) x_k + b_d nu_k + l_d (y_k - y_hat_k)

driven by the mean accelerations ``nu_k`` of (30), with ``exp(A Ta)`` and
``b_d = int_0^Ta exp(A (Ta - tau)) b dtau`` in closed form and the gain ``l_d`` that places
the eigenvalues of ``Phi - l_d C``, also in closed form (:func:`observer_gain`, checked
against Ackermann's formula :func:`ackermann_observer_gain` in complex arithmetic;
``scipy.signal.place_poles`` refuses complex systems).  The matrices of ``chi`` are
recomputed whenever the measured ``omega`` changes (:func:`observer_discretize`, scalar
complex arithmetic).  Every observer is one complex row of the declared layout
:data:`OBSERVER`; prediction and correction are scalar loops over its state, compiled with
the laws.

Also here, for the erratum of (28): the continuous-time gains that make the error dynamics
(27) time-invariant, as corrected in docs/design.md section 5, and the gains as printed.
"""
from __future__ import annotations

import cmath
import math
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from maglev_shaft._jit import njit
from maglev_shaft.layout import Layout

__all__ = [
    "N_STATES",
    "OBSERVER",
    "OBSERVER_STATES",
    "SubsystemObserver",
    "ackermann_observer_gain",
    "continuous_error_matrix",
    "continuous_observer_gains",
    "discrete_matrices",
    "g1_g2",
    "new_observer_row",
    "observer_correct",
    "observer_discretize",
    "observer_gain",
    "observer_predict",
    "printed_observer_gains_28",
]

CArray = NDArray[np.complex128]


#: n! for the series of :func:`g1_g2` (numba freezes the array into the machine code)
_FACT = np.array([float(math.factorial(n)) for n in range(14)])


@njit
def g1_g2(z: complex, T: float) -> tuple[complex, complex, complex]:
    """``e = exp(z)``, ``g1 = T (e^z - 1)/z``, ``g2 = T^2 (e^z - 1 - z)/z^2`` (series near 0)."""
    if abs(z) < 0.1:
        # Taylor series to z^9: truncation error below 1e-16 relative for |z| < 0.1
        g1s, g2s, term = 0j, 0j, 1.0 + 0j
        for n in range(10):
            g1s += term / _FACT[n + 1]
            g2s += term / _FACT[n + 2]
            term *= z
        return cmath.exp(z), T * g1s, T * T * g2s
    e = cmath.exp(z)
    return e, T * (e - 1.0) / z, T * T * (e - 1.0 - z) / (z * z)


def discrete_matrices(phi: complex, Ta: float) -> tuple[CArray, CArray]:
    """``Phi = exp(A(phi) Ta)`` and ``b_d`` of section 5.3 in closed form (:func:`g1_g2`).

    With ``e = exp(phi Ta)``, ``g1 = (e - 1)/phi``, ``g2 = (e - 1 - phi Ta)/phi^2``::

        Phi = [[1, g1, g2], [0, e, g1], [0, 0, 1]],   b_d = (g2, g1, 0).
    """
    e, g1, g2 = g1_g2.py_func(complex(phi) * Ta, Ta)
    Phi = np.array([[1.0, g1, g2], [0.0, e, g1], [0.0, 0.0, 1.0]], dtype=complex)
    return Phi, np.array([g2, g1, 0.0], dtype=complex)


@njit
def observer_gain(e: complex, g1: complex, g2: complex, a2: complex, a1: complex, a0: complex
                  ) -> tuple[complex, complex, complex]:
    """Gain ``l_d`` with ``det(z I - (Phi - l_d C)) = z^3 + a2 z^2 + a1 z + a0``, closed form.

    For ``Phi = [[1, g1, g2], [0, e, g1], [0, 0, 1]]`` of :func:`discrete_matrices` and
    ``C = (1, 0, 0)`` the characteristic polynomial of ``Phi - l C`` is
    ``z^3 + (l0 - 2 - e) z^2 + (e - (l0 - 1)(1 + e) + g1 l1 + g2 l2) z
    + (l0 - 1) e - g1 l1 + (g1^2 - g2 e) l2``; matching the coefficients gives::

        l0 = a2 + 2 + e,
        c1 = a1 - e + (l0 - 1)(1 + e),   c0 = a0 - (l0 - 1) e,
        l2 = (c0 + c1) / (g1^2 - g2 (e - 1)),   l1 = (c1 - g2 l2) / g1.

    ``g1 != 0`` for ``Ta > 0``: the subsystem is observable.
    """
    l0 = a2 + 2.0 + e
    c1 = a1 - e + (l0 - 1.0) * (1.0 + e)
    c0 = a0 - (l0 - 1.0) * e
    l2 = (c0 + c1) / (g1 * g1 - g2 * (e - 1.0))
    return l0, (c1 - g2 * l2) / g1, l2


def ackermann_observer_gain(Phi: CArray, poles: Sequence[complex]) -> CArray:
    """Observer gain ``l`` with ``eig(Phi - l C) = poles`` for ``C = (1, 0, 0)`` (Ackermann).

    ``l = alpha(Phi) O^{-1} e_3`` with the observability matrix ``O = [C; C Phi; C Phi^2]``
    and the desired characteristic polynomial ``alpha``; valid in complex arithmetic.
    """
    Phi = np.asarray(Phi, dtype=complex)
    n = Phi.shape[0]
    coeffs = np.poly(np.asarray(poles, dtype=complex))  # [1, a_{n-1}, ..., a_0]
    alpha = np.zeros_like(Phi)
    Pk = np.eye(n, dtype=complex)
    for c in coeffs[::-1]:
        alpha = alpha + c * Pk
        Pk = Pk @ Phi
    C = np.zeros(n, dtype=complex)
    C[0] = 1.0
    rows = [C]
    for _ in range(n - 1):
        rows.append(rows[-1] @ Phi)
    O = np.array(rows)
    en = np.zeros(n, dtype=complex)
    en[-1] = 1.0
    return alpha @ np.linalg.solve(O, en)


def continuous_observer_gains(c: Sequence[complex], phi: complex, phi_dot: complex = 0.0
                              ) -> tuple[complex, complex, complex]:
    """Gains of the continuous observer (24) giving the time-invariant error dynamics (27).

    For the characteristic polynomial ``lambda^3 + c2 lambda^2 + c1 lambda + c0``
    (``c = (c0, c1, c2)``): ``l1 = c2 + phi``, ``l2 = c1 - phi' + phi l1``, ``l3 = c0``
    (docs/design.md section 5: eq. (28) as printed does not give this polynomial).
    """
    c0, c1, c2 = c
    l1 = c2 + phi
    l2 = c1 - phi_dot + phi * l1
    return l1, l2, c0


def printed_observer_gains_28(c: Sequence[complex], phi: complex, phi_dot: complex = 0.0
                              ) -> tuple[complex, complex, complex]:
    """Eq. (28) exactly as printed in the paper (wrong; kept for the erratum regression test)."""
    c0, c1, c2 = c
    l1 = c0 - phi
    return l1, c1 - phi_dot + phi * (c0 - phi), c2


def continuous_error_matrix(l: Sequence[complex], phi: complex) -> CArray:
    """Observer error matrix ``A_cl`` of (25) for gains ``l`` and ``phi``."""
    l1, l2, l3 = l
    return np.array([[-l1, 1.0, 0.0], [-l2, phi, 1.0], [-l3, 0.0, 0.0]], dtype=complex)


#: the state of one subsystem observer, (21): position, rate, constant disturbance acceleration
OBSERVER_STATES: tuple[str, ...] = ("position", "rate", "beta")
N_STATES = len(OBSERVER_STATES)
#: one subsystem observer as a complex row: the estimate ``x``, ``Phi`` (row-major), ``b_d``,
#: the gain ``l_d``, the ``omega`` the matrices belong to, the ratio ``Theta1/Theta2`` of
#: ``phi = j omega ratio`` (0: time-invariant), ``Ta`` and the designed characteristic
#: polynomial ``(a2, a1, a0)`` of ``Phi - l_d C``.  An extended state (e.g. harmonic
#: disturbances) adds its entries here and its closed form to :func:`observer_discretize`.
OBSERVER = Layout("observer", [("x", N_STATES), ("Phi", N_STATES * N_STATES), ("bd", N_STATES),
                               ("l", N_STATES), ("omega", 1), ("ratio", 1), ("Ta", 1), ("coeffs", N_STATES)])
_X, _PHI, _BD, _L, _OMEGA, _RATIO, _TA, _COEFFS = OBSERVER.offsets("x", "Phi", "bd", "l", "omega", "ratio",
                                                                   "Ta", "coeffs")


@njit
def observer_discretize(o: CArray, omega: float) -> None:
    """``Phi = exp(A(phi) Ta)``, ``b_d`` (:func:`g1_g2`) and the gain ``l_d``
    (:func:`observer_gain`) of the row ``o`` at ``phi = j omega ratio``, (22) and section 5.3;
    nothing to do when ``omega`` is the row's already."""
    if o[_OMEGA].real == omega:
        return
    Ta = o[_TA].real
    e, g1, g2 = g1_g2(1j * omega * o[_RATIO].real * Ta, Ta)
    for j in range(N_STATES * N_STATES):
        o[_PHI + j] = 0.0
    o[_PHI + 0], o[_PHI + 1], o[_PHI + 2] = 1.0, g1, g2
    o[_PHI + 4], o[_PHI + 5] = e, g1
    o[_PHI + 8] = 1.0
    o[_BD + 0], o[_BD + 1], o[_BD + 2] = g2, g1, 0.0
    l0, l1, l2 = observer_gain(e, g1, g2, o[_COEFFS], o[_COEFFS + 1], o[_COEFFS + 2])
    o[_L + 0], o[_L + 1], o[_L + 2] = l0, l1, l2
    o[_OMEGA] = omega


@njit
def observer_predict(o: CArray, nu: complex, out: CArray) -> None:
    """Model prediction one period ahead, ``Phi x + b_d nu`` (section 5.3), into ``out``."""
    for r in range(N_STATES):
        acc = o[_PHI + N_STATES * r] * o[_X]
        for c in range(1, N_STATES):
            acc += o[_PHI + N_STATES * r + c] * o[_X + c]
        out[r] = acc + o[_BD + r] * nu


@njit
def observer_correct(o: CArray, y: complex, nu: complex) -> None:
    """Observer step of section 5.3 in place, ``x_{k+1} = Phi x_k + b_d nu_k + l_d (y_k - x_k[0])``,
    driven by the mean accelerations ``nu`` (30) and the measured position ``y``."""
    innov = y - o[_X]
    new = np.empty(N_STATES, dtype=np.complex128)
    observer_predict(o, nu, new)
    for r in range(N_STATES):
        o[_X + r] = new[r] + o[_L + r] * innov


def new_observer_row(Ta: float, poles: Sequence[complex], ratio: float) -> CArray:
    """A row of :data:`OBSERVER` at ``omega = 0`` with zero estimate."""
    o = np.zeros(OBSERVER.size, dtype=complex)
    _, a2, a1, a0 = (complex(c) for c in np.poly(np.asarray(poles, dtype=complex)))
    o[OBSERVER.slice("coeffs")] = (a2, a1, a0)
    o[_RATIO], o[_TA], o[_OMEGA] = ratio, Ta, math.nan
    observer_discretize(o, 0.0)
    return o


class SubsystemObserver:
    """View of one disturbance-extended subsystem observer ``(x, x', beta)``: a row of
    :data:`OBSERVER` (its own, or with :meth:`view` one of a controller's observer array).

    Parameters
    ----------
    Ta : float
        Sampling period [s].
    poles : sequence of complex
        Desired eigenvalues of ``Phi - l_d C`` (inside the unit circle).
    ratio : float
        ``Theta1/Theta2`` for the tilt subsystem ``chi`` (``phi = j omega ratio``); 0 for
        ``X`` and ``p``.
    """

    def __init__(self, Ta: float, poles: Sequence[complex], ratio: float = 0.0) -> None:
        #: the row (layout :data:`OBSERVER`)
        self.packed: CArray = new_observer_row(Ta, poles, ratio)

    @classmethod
    def view(cls, row: CArray) -> "SubsystemObserver":
        """The observer whose row is ``row`` (no copy)."""
        obs = cls.__new__(cls)
        obs.packed = row
        return obs

    @property
    def ratio(self) -> float:
        """``Theta1/Theta2`` of ``phi = j omega ratio`` (0 for a time-invariant subsystem)."""
        return float(self.packed[_RATIO].real)

    @property
    def x(self) -> CArray:
        """The estimate ``(x, x', beta)`` (a view: item assignment changes the estimate)."""
        return self.packed[OBSERVER.slice("x")]

    @x.setter
    def x(self, value: Sequence[complex]) -> None:
        self.packed[OBSERVER.slice("x")] = value

    def set_omega(self, omega: float) -> None:
        """Recompute ``Phi(omega)``, ``b_d`` and ``l_d`` if ``omega`` changed (tilt subsystem)."""
        if self.ratio:
            observer_discretize(self.packed, float(omega))

    @property
    def Phi(self) -> CArray:
        """``Phi = exp(A(phi) Ta)`` at the current ``omega``."""
        return self.packed[OBSERVER.slice("Phi")].reshape(N_STATES, N_STATES).copy()

    @property
    def bd(self) -> CArray:
        """``b_d`` at the current ``omega``."""
        return self.packed[OBSERVER.slice("bd")].copy()

    @property
    def L(self) -> CArray:
        """Observer gain ``l_d`` at the current ``omega``."""
        return self.packed[OBSERVER.slice("l")].copy()

    def reset(self, position: complex, velocity: complex = 0j, beta: complex = 0j) -> None:
        """Set the estimate ``(x, x', beta)``."""
        self.x = (complex(position), complex(velocity), complex(beta))

    def update(self, y: complex, nu: complex, omega: float = 0.0) -> list[complex]:
        """One observer step (:func:`observer_correct`); returns the prediction for ``t_{k+1}``."""
        self.set_omega(omega)
        observer_correct(self.packed, complex(y), complex(nu))
        return self.x.tolist()

    def predict(self, nu: complex) -> list[complex]:
        """Model prediction one period ahead, ``Phi x + b_d nu``, without changing the estimate."""
        out = np.empty(N_STATES, dtype=complex)
        observer_predict(self.packed, complex(nu), out)
        return out.tolist()

    def error_matrix(self) -> CArray:
        """``Phi - l_d C``: the observer error dynamics at the current ``omega``."""
        C = np.zeros(N_STATES)
        C[0] = 1.0
        return self.Phi - np.outer(self.L, C)
