"""The ISO 14839-3 measurement through the FMUs (orchestrator.paper.margins) against the PID's closed
form (maglev_control.pid_loop): the PID is linear about hover, so the multisine injected at its
output must give the closed-form sampled sensitivity at every excited frequency (measured
agreement 0.02-0.1 %, asserted within 1 %)."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_control.builder import build_controller
from maglev_control.pid import PidController
from maglev_shaft import PAIRS


@pytest.mark.parametrize("omega", [0.0, 500.0])
def test_measured_sensitivity_of_the_pid_equals_its_closed_form(fmu_dir, omega):
    from orchestrator.paper.margins import measure_margins

    res = measure_margins("fig2-pid", fmu_dir, speeds=(omega,), amplitudes=(1.0,))
    ctl = build_controller({}, "pid")
    assert isinstance(ctl, PidController)
    assert {e.axis for e in res.main()} == set(PAIRS)
    for e in res.main():
        closed = ctl.sensitivity(e.f, omega)[:, PAIRS.index(e.axis), PAIRS.index(e.axis)]
        err = np.abs(np.abs(e.S) - np.abs(closed)) / np.abs(closed)
        assert np.max(err) < 0.01, (e.axis, float(e.f[np.argmax(err)]), float(np.max(err)))
        if omega == 0.0:
            assert e.zone == "A"
        assert e.peak == pytest.approx(float(np.max(np.abs(closed))), rel=0.01)
