"""The sensitivity measurement of ``orchestrate margins`` (orchestrator/paper/margins.py, docs/design.md
section 11): a known linear loop recovered, linearity, the ISO 14839-3 zones, the closed-form
helper, and the flatness controllers' (current and voltage) measured S against their linearized
sampled loops."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_control.pid_loop import iso_zone, sampled_shaft
from orchestrator.paper.margins import (
    AXES,
    closed_loop_response,
    design_multisine,
    measure_margins,
    sensitivity_peak,
    write_margins,
)

ROOT = Path(__file__).resolve().parents[2]
STANDIN = ROOT / "tests" / "margins_standin"
MASSES = {"vy": 2.0, "vz": 2.5, "hy": 3.0, "hz": 3.5, "x": 4.0}    # as in linear_axes_plant.py
K_S, KP, KD, TA = 3.0e4, 1.25e5, 850.0, 1e-3


# ----------------------------------------------------------------------------- zones, helpers
def test_zone_limits_are_those_of_iso_14839_3() -> None:
    assert [iso_zone(x) for x in (1.0, 2.999, 3.0, 3.999, 4.0, 4.999, 5.0, 40.0)] == list("AABBCCDD")
    assert iso_zone(float("nan")) == "D" and iso_zone(float("inf")) == "D"
    # the dB values quoted with the zones
    assert [round(20 * math.log10(x), 1) for x in (3.0, 4.0, 5.0)] == [9.5, 12.0, 14.0]


def test_peak_and_its_frequency() -> None:
    f = np.array([10.0, 20.0, 30.0])
    assert sensitivity_peak(f, np.array([1.0, -2.5j, 2.0])) == (2.5, 20.0)


def test_multisine_is_periodic_odd_and_scaled() -> None:
    ms = design_multisine(1e-3, f_min=10.0, f_base=1.0)
    assert ms.n_period == 1000
    assert np.all(ms.lines % 2 == 1) and ms.lines[0] == 11 and ms.lines[-1] == 499
    assert 15 not in ms.lines and 23 not in ms.lines and len(ms.lines) == 184   # odd detection lines
    x = ms.signal(3000, 2.0)
    assert np.max(np.abs(x)) == pytest.approx(2.0, rel=1e-12)
    assert np.allclose(x[:1000], x[1000:2000]) and np.allclose(x[:1000], x[2000:])
    X = np.fft.rfft(x[:1000])
    excited = np.zeros(len(X), dtype=bool)
    excited[ms.lines] = True
    assert np.max(np.abs(X[~excited])) < 1e-9 * np.min(np.abs(X[excited]))
    assert np.allclose(np.abs(X[excited]), np.abs(X[excited][0]))          # equal line amplitudes


def test_zero_order_hold_of_a_double_integrator() -> None:
    Ad, Bd = sampled_shaft([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], 0.1)
    assert np.allclose(Ad, [[1.0, 0.1], [0.0, 1.0]]) and np.allclose(Bd, [[0.005], [0.1]])


def _pd_controller(kp: float, kd: float, Ta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The stand-in's PD as a state space with inputs (s, exc), outputs (F_cmd, F_ctl, F_cmd):
    state = previous s."""
    Ac, Bc = np.array([[0.0]]), np.array([[1.0, 0.0]])
    c_ctl = np.array([[kd / Ta]]), np.array([[-(kp + kd / Ta), 0.0]])
    Cc = np.vstack([c_ctl[0], c_ctl[0], c_ctl[0]])
    Dc = np.vstack([c_ctl[1] + [0.0, 1.0], c_ctl[1], c_ctl[1] + [0.0, 1.0]])
    return Ac, Bc, Cc, Dc


def _standin_S(m: float, f: np.ndarray) -> np.ndarray:
    """Closed form of the stand-in loop, written out: ``S = 1/(1 + C(z) P(z)/z)`` with the exact
    sampled ``P`` of ``m s'' = k_s s + F`` and ``C = kp + kd (1 - 1/z)/Ta``."""
    lam = math.sqrt(K_S / m)
    c = math.cosh(lam * TA)
    z = np.exp(2j * np.pi * f * TA)
    P = (c - 1.0) / K_S * (z + 1.0) / (z * z - 2.0 * c * z + 1.0)
    C = KP + KD * (1.0 - 1.0 / z) / TA
    return 1.0 / (1.0 + C * P / z)


def test_closed_loop_helper_reproduces_the_written_out_form() -> None:
    m = 3.0
    f = np.linspace(10.0, 499.0, 50)
    plant = ([[0.0, 1.0], [K_S / m, 0.0]], [[0.0], [1.0 / m]], [[1.0, 0.0]])
    H = closed_loop_response(plant, _pd_controller(KP, KD, TA), TA, f, n_y=1, n_u=1)
    S = H[:, 1, 0] / (H[:, 1, 0] - H[:, 0, 0])
    assert np.allclose(S, _standin_S(m, f), rtol=1e-9)
    assert np.allclose(H[:, 1, 0], S, rtol=1e-9)                 # F_cmd/exc is S itself
    # the loop is stable: the characteristic polynomial's roots inside the unit circle
    lam = math.sqrt(K_S / m)
    c, b = math.cosh(lam * TA), (math.cosh(lam * TA) - 1.0) / K_S
    # z^2 (z^2 - 2 c z + 1) + b (z + 1) (kp z + kd (z - 1)/Ta) = 0
    poly = np.polyadd(np.polymul([1.0, 0.0, 0.0], [1.0, -2.0 * c, 1.0]),
                      b * np.polymul([1.0, 1.0], [KP + KD / TA, -KD / TA]))
    assert np.max(np.abs(np.roots(poly))) < 1.0


# ----------------------------------------------------------------------------- stand-in FMUs
@pytest.fixture(scope="module")
def standin_scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scenario of the stand-in plant and controller FMUs (pythonfmu3)."""
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 is in the test extra")
    from pythonfmu3 import FmuBuilder

    dest = tmp_path_factory.mktemp("standin")
    saved = list(sys.path)
    try:
        fmus = {name: Path(FmuBuilder.build_FMU(STANDIN / f"{name}.py", dest=dest))
                for name in ("linear_axes_plant", "linear_axes_controller")}
    finally:
        sys.path[:] = saved
        for name in ("linear_axes_plant", "linear_axes_controller"):
            sys.modules.pop(name, None)
    explicit = ",\n".join(f'  ["controller.F_cmd_{ax}", "plant.F_{ax}"]' for ax in AXES)
    path = dest / "standin.toml"
    path.write_text(f"""[scenario]
name = "standin"
stop_time = 0.01
step_size = 0.001

[fmus.plant]
fmu = "{fmus['linear_axes_plant'].as_posix()}"

[fmus.controller]
fmu = "{fmus['linear_axes_controller'].as_posix()}"

[connections]
auto = true
explicit = [
{explicit}
]

[record]
variables = ["plant.s_vy"]
""")
    return path


def test_known_linear_loop_is_recovered_within_2_percent(standin_scenario: Path, tmp_path: Path) -> None:
    res = measure_margins(standin_scenario, speeds=(0.0,), amplitudes=(2.0, 0.5), settle=0.1)
    assert res.Ta == TA and res.settings["injection"] == "fmu"
    for ax in AXES:
        e = res.get(ax, 0.0)
        exact = _standin_S(MASSES[ax], e.f)
        assert e.f[0] == pytest.approx(11.0) and e.f[-1] == pytest.approx(499.0)
        assert np.max(np.abs(e.S - exact) / np.abs(exact)) < 0.02, ax
        assert e.zone == iso_zone(float(np.max(np.abs(exact))))
        assert e.distortion_dB < -80.0                         # linear: nothing at the unexcited lines
    # the stand-in's axes span zones A and B
    assert {res.get(ax, 0.0).zone for ax in AXES} == {"A", "B"}
    # linearity: the half amplitude gives the same S
    assert max(res.linearity().values()) < 1e-6
    paths = write_margins(res, tmp_path / "out")
    assert all(p.is_file() and p.stat().st_size > 0 for p in paths.values())
    rows = paths["csv"].read_text().splitlines()
    assert rows[0].startswith("omega_rad_s,axis,amplitude,f_Hz,abs_S")
    assert len(rows) == 1 + 2 * len(AXES) * len(res.get("vy", 0.0).f)


def test_unknown_axis_and_bad_amplitude_are_one_line_errors(standin_scenario: Path) -> None:
    with pytest.raises(ValueError, match="unknown bearing axis 'vq'"):
        measure_margins(standin_scenario, axes=("vq",))
    with pytest.raises(ValueError, match="amplitudes"):
        measure_margins(standin_scenario, amplitudes=(0.0,))


# ----------------------------------------------------------------------------- the flatness controller
@pytest.mark.parametrize(("discretization", "axes"), [(1, AXES), (0, ("vy", "hy"))])
def test_flatness_controller_measured_S_equals_its_closed_form(fmu_dir: Path, discretization: int,
                                                              axes: tuple[str, ...]) -> None:
    """Through the FMUs (plant and controller at their defaults, hover at rest, small amplitude)
    against the closed form of the linearized sampled loop within 5 % at every line; the
    mean-value discretization on the loaded pairs only (docs/design.md section 11)."""
    from orchestrator.paper.flatness_margins import flatness_sensitivity

    res = measure_margins("fig2-mean", fmu_dir, speeds=(0.0,), axes=axes, amplitudes=(1.0, 0.5),
                          overrides={"controller.discretization": discretization})
    S = flatness_sensitivity({"discretization": discretization}, 0.0, res.get(axes[0], 0.0).f, axes)
    for ax in axes:
        e = res.get(ax, 0.0, 0.5)
        assert np.max(np.abs(e.S - S[ax]) / np.abs(S[ax])) < 0.05, ax
        assert 3.0 < e.peak < 4.5 and e.zone in ("B", "C")          # the defaults: not zone A
    # two amplitudes, one S: the loaded pairs within 0.1 %; at the unloaded pairs the pair force
    # k i^2/gap^2 is bilinear in the current and the gap about zero force (about 2 % here)
    lin = res.linearity()
    assert max(v for (_, ax), v in lin.items() if ax in ("vy", "hy")) < 1e-3
    assert max(lin.values()) < 0.05


# ----------------------------------------------------------------------------- the voltage controller
def test_voltage_controller_measured_S_equals_its_closed_form(fmu_dir: Path) -> None:
    """fig4 (ShaftControllerVoltage, Ta = 0.5 ms) through the FMUs against the closed form of its
    linearized sampled loop (plant with flux linkages, the controller's sample linearized in its
    observers, remembered voltages and predicted positions) within 0.1 % at every line.  With the
    excitation also in the law's first pass, F_ctl had a direct path from the excitation and the
    measured S was biased by about 0.68 at every line (max|S| 1.11 instead of 1.65): this test
    fails on that."""
    from orchestrator.paper.flatness_margins import voltage_sensitivity
    from orchestrator.scenario import load_scenario

    axes = ("vy", "vz", "x")
    res = measure_margins("fig4", fmu_dir, speeds=(0.0,), axes=axes, amplitudes=(2.0, 1.0))
    assert res.Ta == 5e-4 and res.settings["injection"] == "fmu"
    values = {k: v for k, v in load_scenario("fig4", fmu_dir).instance("controller").parameters.items()
              if k != "trajectory"}
    S = voltage_sensitivity(values, 0.0, res.get("vy", 0.0).f, axes)
    for ax in axes:
        e = res.get(ax, 0.0, 1.0)
        assert e.f[0] == pytest.approx(11.0) and e.f[-1] == pytest.approx(997.0)
        # measured: 3e-7 (the smooth split is differentiable, the loop linear at 1 N)
        assert np.max(np.abs(e.S - S[ax]) / np.abs(S[ax])) < 1e-3, ax
        assert abs(e.S[0]) < 0.05                                 # the loop acts at low frequency
        assert 1.4 < e.peak < 2.0 and e.zone == "A"
    assert max(res.linearity().values()) < 0.01
