"""maglev_control.observer: the closed-form gain of the time-varying complex observer."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_control.observer import SubsystemObserver, ackermann_observer_gain, discrete_matrices
from maglev_shaft import ShaftParameters

P = ShaftParameters()


@pytest.mark.parametrize("omega", [0.0, 35.0, 500.0, -2500.0, 1.0e4])
def test_closed_form_observer_gain_equals_ackermann(omega: float) -> None:
    poles = (np.exp(-1.25),) * 3
    obs = SubsystemObserver(1e-3, poles, P.Theta1 / P.Theta2)
    obs.set_omega(omega)
    Phi, bd = discrete_matrices(1j * omega * P.Theta1 / P.Theta2, 1e-3)
    L = ackermann_observer_gain(Phi, poles)
    assert np.allclose(obs.L, L, rtol=1e-11, atol=0)
    assert np.allclose(obs.Phi, Phi, rtol=1e-14, atol=0) and np.allclose(obs.bd, bd, rtol=1e-14, atol=0)
    # characteristic polynomial of the error dynamics is the designed one
    assert np.allclose(np.poly(obs.error_matrix()), np.poly(np.array(poles)), atol=1e-12)
