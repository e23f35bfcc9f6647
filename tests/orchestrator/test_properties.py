"""Property-based tests (hypothesis): force allocation, trajectory parser, scenario loader."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from maglev_control import Reference, TrajectoryError
from maglev_shaft import ShaftModel, ShaftParameters
from orchestrator.errors import ScenarioError
from orchestrator.scenario import scenario_from_dict

P = ShaftParameters()
M = ShaftModel(P)
I_MAX = 8.0

radial = st.floats(-0.2e-3, 0.2e-3)
tilt = st.floats(-0.8e-3, 0.8e-3)


@settings(max_examples=300, deadline=None)
@given(X=st.floats(-0.25e-3, 0.25e-3), Y=radial, Z=radial, psi=tilt, theta=tilt,
       frac=st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5))
def test_allocation_meets_any_admissible_force_with_one_coil_per_pair(X, Y, Z, psi, theta, frac):
    q = np.array([X, Y, Z, psi, theta, 0.0])
    gaps = M.air_gaps(q)
    assume(np.all(gaps > 0.1e-3))
    # the largest force each pair can make in each direction within the current limit
    f_pos = M.k[0::2] * (I_MAX / gaps[0::2]) ** 2
    f_neg = M.k[1::2] * (I_MAX / gaps[1::2]) ** 2
    F = np.where(np.array(frac) >= 0, np.array(frac) * f_pos, np.array(frac) * f_neg)
    i = M.currents_for_pair_forces(F, gaps)
    assert np.all(np.isfinite(i)) and np.all(i >= 0.0)
    assert np.all(i <= I_MAX * (1 + 1e-12))
    assert np.all(np.minimum(i[0::2], i[1::2]) == 0.0)
    assert np.allclose(M.pair_forces(M.coil_forces(i, gaps)), F, rtol=1e-12, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(F=st.lists(st.floats(-500.0, 500.0), min_size=5, max_size=5), bias=st.floats(0.0, 3.0))
def test_smooth_allocation_meets_the_force_for_any_bias(F, bias):
    f = M.smooth_coil_forces(np.array(F), bias)
    assert np.all(np.isfinite(f)) and np.all(f >= 0.0)
    assert np.allclose(f[0::2] - f[1::2], F, rtol=1e-12, atol=1e-10)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.text(max_size=6),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(
        st.sampled_from(["X", "Y", "Z", "psi", "theta", "ellipse", "spin", "moves", "initial", "start",
                         "duration", "to", "t_star", "r_y", "r_z", "Omega", "omega0", "phi0", "bogus"]),
        children, max_size=4),
    max_leaves=12)


@settings(max_examples=300, deadline=None)
@given(spec=json_values)
def test_trajectory_parser_accepts_or_refuses_cleanly(spec):
    """Any JSON value: either a usable Reference or a TrajectoryError, nothing else."""
    try:
        text = json.dumps(spec)
    except ValueError:
        return
    try:
        ref = Reference(text)
    except TrajectoryError as exc:
        assert str(exc).startswith("trajectory")
        return
    r, rd, rdd = ref.evaluate(np.linspace(0.0, 0.2, 7))
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(rd)) and np.all(np.isfinite(rdd))


@settings(max_examples=150, deadline=None)
@given(moves=st.lists(st.tuples(st.floats(0.0, 0.01), st.floats(1e-4, 0.01), st.floats(-2e-4, 2e-4)),
                      min_size=1, max_size=6),
       initial=st.floats(-2e-4, 2e-4))
def test_valid_move_sequences_end_at_their_last_set_point(moves, initial):
    spec, t = [], 0.0
    for gap, dur, to in moves:          # consecutive, non-overlapping moves
        t += gap
        spec.append({"start": t, "duration": dur, "to": to})
        t += dur
    ref = Reference({"Y": {"initial": initial, "moves": spec}})
    r0, _, _ = ref.evaluate(0.0 if spec[0]["start"] > 0 else -1.0)
    r_end, rd_end, _ = ref.evaluate(t + 1e-3)
    assert r_end[1] == pytest.approx(spec[-1]["to"], abs=1e-18)
    assert rd_end[1] == 0.0
    assert r0[1] == pytest.approx(initial, abs=1e-18)


BASE = {"scenario": {"name": "p", "stop_time": 0.002, "step_size": 0.001},
        "fmus": {"plant": {"fmu": "ShaftPlantCurrent", "unconnected": ["*"], "parameters": {"Y_0": 0.0}}},
        "connections": {"auto": True},
        "record": {"variables": ["plant.Y"]},
        "metrics": {"sample_period": 0.001}, "plot": {"kind": "timeseries"}}
TABLES = [(), ("scenario",), ("fmus", "plant"), ("connections",), ("record",), ("metrics",), ("plot",)]
#: valid keys of [metrics] and [plot] (orchestrator.metrics, orchestrator.plots)
_METRICS_PLOT_KEYS = ("sample_period", "phases", "tracking", "orbit", "coils", "excursion", "jitter",
                      "health", "expect", "max_abs_error_m", "kind", "columns")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.sampled_from(TABLES), key=st.from_regex(r"[a-z][a-z_]{2,10}", fullmatch=True))
def test_scenario_loader_refuses_unknown_keys_everywhere(fmu_dir, where, key):
    raw = copy.deepcopy(BASE)
    table = raw
    for part in where:
        table = table[part]
    assume(key not in table and key not in ("fmus", "events", "metrics", "plot", "scenario", "connections",
                                            "record", "parameters", "fmu", "name", "stop_time", "step_size",
                                            "description", "auto", "explicit", "variables")
           and key not in _METRICS_PLOT_KEYS)
    table[key] = 1
    with pytest.raises(ScenarioError, match=key):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2),
                       st.floats(allow_nan=True)),
       field=st.sampled_from(["stop_time", "step_size"]))
def test_scenario_loader_refuses_bad_values_with_scenario_error(fmu_dir, value, field):
    raw = copy.deepcopy(BASE)
    raw["scenario"][field] = value
    if isinstance(value, float) and math.isfinite(value) and value > 0:
        try:
            scenario_from_dict(raw, fmu_dir=fmu_dir)
        except ScenarioError:
            pass                                  # e.g. not a multiple of the step
        return
    with pytest.raises(ScenarioError):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


def test_absurd_step_counts_are_refused(fmu_dir):
    raw = copy.deepcopy(BASE)
    raw["scenario"]["step_size"] = 1e-12
    with pytest.raises(ScenarioError, match="unit mistake"):
        scenario_from_dict(raw, fmu_dir=fmu_dir)
