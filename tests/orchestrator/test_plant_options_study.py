"""The plant-options study's values and the built-in scenarios that carry them (no FMUs)."""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from maglev_plant.builder import plant_parameters
from orchestrator.paper.plant_options import ALL_TYPICAL, EFFECTS, variant_parameters

SCENARIOS = Path(__file__).resolve().parents[2] / "orchestrator" / "scenarios"


def _plant(name: str) -> dict[str, float]:
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    return dict(data["fmus"]["plant"]["parameters"])


@pytest.mark.parametrize("effect", EFFECTS, ids=lambda e: e.name)
def test_scenarios_carry_the_study_values(effect) -> None:
    fig = "fig3" if effect.name == "runout" else "fig2"
    for suffix, values in (("", effect.typical), ("-severe", effect.severe)):
        plant = _plant(f"{fig}-{effect.name}{suffix}")
        assert {k: plant[k] for k in values} == dict(values)
        base = _plant(f"{fig}-mean")
        assert {k: v for k, v in plant.items() if k not in values} == base     # nothing else changed
    assert {k: _plant("fig2-all")[k] for k in ALL_TYPICAL} == ALL_TYPICAL


def test_every_study_parameter_is_a_plant_parameter_and_off_by_default() -> None:
    specs = {p.name: p for p in plant_parameters("current")}
    for e in EFFECTS:
        for values in (e.typical, e.severe):
            for name, value in values.items():
                assert name in specs, name
                assert value != specs[name].default or name == "aaf_order" or "phase" in name, name
    assert variant_parameters("ideal") == {}
    assert variant_parameters("eddy-severe") == {"eddy_tau": 6e-4}
    for name in ("amp_V_bus", "amp_f_pwm", "noise_density", "aaf_cutoff", "eddy_tau", "sat_B", "runout1_Y_mv"):
        assert specs[name].default == 0.0


def test_the_section_names_each_limit_where_it_starts(tmp_path: Path) -> None:
    from orchestrator.paper.plant_options import SCANS, _Row, _scan_variant, _section

    mean = "flatness, mean-value"
    eddy = next(s for s in SCANS if s.parameter == "eddy_tau")
    errors = (8.0, 12.0, 16.0, 30.0, 60.0, 200.0)                      # crosses 15 um at the third value
    rows = [_Row(mean, "fig2", _scan_variant(eddy, v), e, 3.0, 0.3, e > 100.0, "ok")
            for v, e in zip(eddy.values, errors, strict=True)]
    rows += [_Row(mean, "fig2", "ideal", 11.9, 3.66, 0.28, False, "ok"),
             _Row(mean, "fig2", "all-typical", 16.5, 3.7, 0.3, False, "ok"),
             _Row(mean, "fig2", "eddy-severe", 40.0, 3.7, 0.3, True, "ok")]
    text = _section(rows, tmp_path, {"ideal": [2.1, 95.0, "A"], "eddy-severe": None})
    line = next(x for x in text.splitlines() if x.startswith("| eddy | `eddy_tau`"))
    assert "error >= 15 um from 0.2 ms" in line and "touchdown from 1 ms" in line
    assert "Fig. 2 max error 16.50 um" in text and "NOT met" in text
    assert "touchdown in eddy-severe (NOT met)" in text
    assert "| ideal | 2.10 | 95 | A |" in text and "| eddy-severe | not measured |" in text


def test_the_flatness_runs_know_the_plant_lags_and_the_pid_is_the_tracking_one() -> None:
    import math

    from maglev_control.builder import controller_parameters
    from orchestrator.paper.plant_options import CONTROLLERS, LAG_PARAMETERS, _overrides, lag_settings

    names = {p.name for p in controller_parameters("current")}
    assert set(LAG_PARAMETERS.values()) <= names
    sev = lag_settings(variant_parameters("sensors-severe"))
    assert sev["lag_aaf_cutoff"] == 500.0 and sev["lag_aaf_order"] == 2
    assert sev["s_obs"] == pytest.approx(2 * math.pi * 500.0 / 5)
    assert lag_settings(variant_parameters("sensors-typical"))["s_obs"] == 1250.0     # 2 kHz: the default
    assert lag_settings(variant_parameters("eddy-severe")) == {"lag_eddy_tau": 6e-4}
    assert lag_settings({}) == {}
    over = _overrides("fig2-mean", "all-typical")
    assert over["controller.lag_amp_tau"] == repr(5e-5) and over["controller.lag_amp_V_bus"] == repr(300.0)
    assert not any(k.startswith("controller.") for k in _overrides("fig2-pid-tracking", "all-typical"))
    assert _overrides("fig3-pid", "ideal")["controller.i0"] == "1.15"
    assert CONTROLLERS[2][1] == "fig2-pid-tracking"

def test_the_figure_marks_a_touchdown_where_it_lies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchestrator.paper.plant_options import _figure, _Row

    mean, quasi = "flatness, mean-value", "flatness, quasi-continuous"
    by = {(c, f, v): _Row(c, f, v, e, 3.0, 0.3, td, "ok")
          for c, f, v, e, td in ((mean, "fig2", "ideal", 11.9, False), (quasi, "fig2", "ideal", 32.5, False),
                                 (mean, "fig2", "amplifier-severe", 32.0, False),
                                 (quasi, "fig2", "amplifier-severe", 382.6, True),
                                 (mean, "fig3", "ideal", 3.9, False), (quasi, "fig3", "ideal", 15.2, False))}
    kept: list[Any] = []
    monkeypatch.setattr(plt, "close", kept.append)                   # keep the figure to look at
    assert _figure(by, [mean, quasi], ["ideal", "amplifier-severe"], tmp_path) == str(
        Path("plant-options") / "plant-options.png")
    assert (tmp_path / "plant-options" / "plant-options.png").is_file()
    ax2 = kept[0].axes[0]
    hatched = [p for p in ax2.patches if p.get_hatch()]
    assert len(hatched) == 1 and abs(hatched[0].get_height() - 382.6) < 1e-9    # drawn at its value
    assert [t.get_text() for t in ax2.texts] == ["TD"]
    assert "TD: touched a backup bearing (hatched)" in [t.get_text() for t in ax2.get_legend().get_texts()]
    assert not [p for p in kept[0].axes[1].patches if p.get_hatch()] and not kept[0].axes[1].texts
    assert ax2.get_yscale() == "log" and ax2.yaxis.get_major_formatter().__class__.__name__ == "LogFormatter"
