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
recomputed whenever the measured ``omega`` changes (a few microseconds of scalar complex
arithmetic).

Also here, for the erratum of (28): the continuous-time gains that make the error dynamics
(27) time-invariant, as corrected in docs/design.md section 5, and the gains as printed.
"""
from __future__ import annotations

import cmath
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PACK_B",
    "PACK_L",
    "PACK_P",
    "PACK_SIZE",
    "PACK_X",
    "SubsystemObserver",
    "ackermann_observer_gain",
    "continuous_error_matrix",
    "continuous_observer_gains",
    "discrete_matrices",
    "observer_correct",
    "observer_gain",
    "observer_predict",
    "printed_observer_gains_28",
]

CArray = NDArray[np.complex128]


def _g1_g2(z: complex, T: float) -> tuple[complex, complex, complex]:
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


_FACT = [1.0]
for _n in range(1, 14):
    _FACT.append(_FACT[-1] * _n)


def discrete_matrices(phi: complex, Ta: float) -> tuple[CArray, CArray]:
    """``Phi = exp(A(phi) Ta)`` and ``b_d`` of section 5.3 in closed form.

    With ``e = exp(phi Ta)``, ``g1 = (e - 1)/phi``, ``g2 = (e - 1 - phi Ta)/phi^2``::

        Phi = [[1, g1, g2], [0, e, g1], [0, 0, 1]],   b_d = (g2, g1, 0).
    """
    e, g1, g2 = _g1_g2(complex(phi) * Ta, Ta)
    Phi = np.array([[1.0, g1, g2], [0.0, e, g1], [0.0, 0.0, 1.0]], dtype=complex)
    return Phi, np.array([g2, g1, 0.0], dtype=complex)


def observer_gain(e: complex, g1: complex, g2: complex, coeffs: Sequence[complex]
                  ) -> tuple[complex, complex, complex]:
    """Gain ``l_d`` with ``det(z I - (Phi - l_d C)) = z^3 + a2 z^2 + a1 z + a0``, closed form.

    For ``Phi = [[1, g1, g2], [0, e, g1], [0, 0, 1]]`` of :func:`discrete_matrices` and
    ``C = (1, 0, 0)`` the characteristic polynomial of ``Phi - l C`` is
    ``z^3 + (l0 - 2 - e) z^2 + (e - (l0 - 1)(1 + e) + g1 l1 + g2 l2) z
    + (l0 - 1) e - g1 l1 + (g1^2 - g2 e) l2``; matching the coefficients gives::

        l0 = a2 + 2 + e,
        c1 = a1 - e + (l0 - 1)(1 + e),   c0 = a0 - (l0 - 1) e,
        l2 = (c0 + c1) / (g1^2 - g2 (e - 1)),   l1 = (c1 - g2 l2) / g1.

    Parameters
    ----------
    e, g1, g2 : complex
        Entries of ``Phi`` (``g1 != 0`` for ``Ta > 0``: the subsystem is observable).
    coeffs : sequence of complex
        ``(1, a2, a1, a0)``, e.g. ``numpy.poly(poles)``.
    """
    _, a2, a1, a0 = (complex(c) for c in coeffs)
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


#: columns of :attr:`SubsystemObserver.packed`: the estimate ``(x, x', beta)``, then the
#: entries ``Phi[0,1], Phi[0,2], Phi[1,1], Phi[1,2]``, ``b_d[0], b_d[1]`` and the gain ``l_d``
PACK_X, PACK_P, PACK_B, PACK_L, PACK_SIZE = 0, 3, 7, 9, 12


def observer_correct(x0: complex, x1: complex, x2: complex, p01: complex, p02: complex,
                     p11: complex, p12: complex, b0: complex, b1: complex, l0: complex,
                     l1: complex, l2: complex, y: complex, nu: complex
                     ) -> tuple[complex, complex, complex]:
    """Observer step ``x_{k+1} = Phi x_k + b_d nu_k + l_d (y_k - x_k[0])`` of section 5.3
    (``Phi[0] = (1, p01, p02)``, ``Phi[1] = (0, p11, p12)``, ``Phi[2] = (0, 0, 1)``,
    ``b_d = (b0, b1, 0)``).

    Scalar arithmetic only: the observer calls it as Python, the compiled voltage kernel
    (:mod:`maglev_control.kernels`) as machine code.  With a zero gain it is the model
    prediction ``Phi x + b_d nu`` (:func:`observer_predict`).
    """
    innov = y - x0
    return (x0 + p01 * x1 + p02 * x2 + b0 * nu + l0 * innov,
            p11 * x1 + p12 * x2 + b1 * nu + l1 * innov,
            x2 + l2 * innov)


def observer_predict(x0: complex, x1: complex, x2: complex, p01: complex, p02: complex,
                     p11: complex, p12: complex, b0: complex, b1: complex, nu: complex
                     ) -> tuple[complex, complex, complex]:
    """Model prediction ``Phi x + b_d nu``: :func:`observer_correct` with zero gain."""
    return observer_correct(x0, x1, x2, p01, p02, p11, p12, b0, b1, 0j, 0j, 0j, x0, nu)


@dataclass
class SubsystemObserver:
    """Discrete observer of one disturbance-extended subsystem ``(x, x', beta)``.

    The estimate and the matrices at the current ``omega`` are kept in one complex row,
    :attr:`packed` (columns :data:`PACK_X`, ...), which the compiled voltage kernel reads and
    updates in place.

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

    Ta: float
    poles: tuple[complex, ...]
    ratio: float = 0.0

    def __post_init__(self) -> None:
        self.packed: CArray = np.zeros(PACK_SIZE, dtype=complex)
        self._omega: float | None = None
        self._coeffs = tuple(complex(c) for c in np.poly(np.asarray(self.poles, dtype=complex)))
        self._set_omega(0.0)

    @property
    def x(self) -> CArray:
        """The estimate ``(x, x', beta)`` (a view: item assignment changes the estimate)."""
        return self.packed[PACK_X:PACK_X + 3]

    @x.setter
    def x(self, value: Sequence[complex]) -> None:
        self.packed[PACK_X:PACK_X + 3] = value

    def set_omega(self, omega: float) -> None:
        """Recompute ``Phi(omega)``, ``b_d`` and ``l_d`` if ``omega`` changed (tilt subsystem)."""
        if self.ratio:
            self._set_omega(float(omega))

    def _set_omega(self, omega: float) -> None:
        if omega == self._omega:
            return
        # scalars of discrete_matrices and observer_gain (pure-Python complex arithmetic)
        e, g1, g2 = _g1_g2(1j * omega * self.ratio * self.Ta, self.Ta)
        self._p = (g1, g2, e, g1)
        self._b = (g2, g1)
        self._l = observer_gain(e, g1, g2, self._coeffs)
        self.packed[PACK_P:] = self._p + self._b + self._l
        self._omega = omega

    @property
    def Phi(self) -> CArray:
        """``Phi = exp(A(phi) Ta)`` at the current ``omega`` (:func:`discrete_matrices`)."""
        g1, g2, e, _ = self._p
        return np.array([[1.0, g1, g2], [0.0, e, g1], [0.0, 0.0, 1.0]], dtype=complex)

    @property
    def bd(self) -> CArray:
        """``b_d`` at the current ``omega`` (:func:`discrete_matrices`)."""
        return np.array([self._b[0], self._b[1], 0.0], dtype=complex)

    @property
    def L(self) -> CArray:
        """Observer gain ``l_d`` at the current ``omega`` (:func:`observer_gain`)."""
        return np.array(self._l, dtype=complex)

    def reset(self, position: complex, velocity: complex = 0j, beta: complex = 0j) -> None:
        """Set the estimate ``(x, x', beta)``."""
        self.x = (complex(position), complex(velocity), complex(beta))

    def update(self, y: complex, nu: complex, omega: float = 0.0) -> list[complex]:
        """One observer step (:func:`observer_correct`).

        Parameters
        ----------
        y : complex
            Measured position at ``t_k``.
        nu : complex
            Mean acceleration (30) of the inputs applied on ``[t_k, t_{k+1})``.
        omega : float
            Measured spin rate (only used when ``ratio != 0``).

        Returns
        -------
        list of complex
            The prediction ``(x, x', beta)`` for ``t_{k+1}``.
        """
        if self.ratio:
            self._set_omega(float(omega))
        new = observer_correct(*self.packed[PACK_X:PACK_X + 3].tolist(), *self._p, *self._b, *self._l,
                               y, nu)
        self.packed[PACK_X:PACK_X + 3] = new
        return list(new)

    def predict(self, nu: complex) -> list[complex]:
        """Model prediction one period ahead, ``Phi x + b_d nu``, without changing the estimate."""
        return list(observer_predict(*self.packed[PACK_X:PACK_X + 3].tolist(), *self._p, *self._b, nu))

    def error_matrix(self) -> CArray:
        """``Phi - l_d C``: the observer error dynamics at the current ``omega``."""
        C = np.array([1.0, 0.0, 0.0])
        return self.Phi - np.outer(self.L, C)
