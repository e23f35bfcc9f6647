"""orchestrator.native_loop: the master's C loop gives what its Python loop gives.

The same scenarios run through :class:`~orchestrator.master.Master` twice, with the C loop
(``native=True``, the default) and without it: the CSV files are equal byte for byte (events
split the C loop's chunks; the steps with an event run in Python), a failing FMI call inside
the C loop raises the error the Python loop raises and keeps the same rows, and the runs the C
loop must not drive (test signals, mapped or non-Real blocks) are left to Python.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_master import H, _plant_and_source, test_fmus  # noqa: F401 - the fixture of the test FMUs

from orchestrator.errors import FmuCallError
from orchestrator.master import Master
from orchestrator.native_loop import NativeLoop, library
from orchestrator.scenario import load_scenario, scenario_from_dict

pytestmark = pytest.mark.skipif(library() is None, reason="the C loop needs a C compiler")


def _csv(sc: Any, out: Path, native: bool) -> bytes:
    master = Master(sc, out, native=native)
    master.run()
    assert master.csv_path is not None
    return master.csv_path.read_bytes()


@pytest.mark.parametrize("name, overrides", [
    ("fig2-mean", {"scenario.stop_time": "0.03"}),                          # step Ta/10
    ("dropout", {"scenario.stop_time": "0.03"}),                            # two events inside
    ("fig4", {"scenario.stop_time": "0.01"}),                               # the voltage pair
    ("plant-drop", {}),                                                     # one FMU, touchdown
])
def test_the_c_loop_writes_the_csv_of_the_python_loop(fmu_dir: Path, tmp_path: Path, name: str,
                                                      overrides: dict[str, str]) -> None:
    sc = load_scenario(name, fmu_dir, overrides)
    fast = _csv(sc, tmp_path / "c", True)
    slow = _csv(sc, tmp_path / "python", False)
    assert fast == slow
    assert fast.count(b"\n") == sc.n_steps + 2                  # header and every point


def _watched(master: Master) -> list[Any]:
    """What the master's ``_native_loop`` returns during its run (the C loop or ``None``)."""
    taken: list[Any] = []
    original = master._native_loop

    def watch(instances: Any, row: Any) -> Any:
        taken.append(original(instances, row))
        return taken[-1]
    master._native_loop = watch  # type: ignore[method-assign]
    return taken


def test_the_c_loop_is_taken_where_it_may_run(fmu_dir: Path) -> None:
    sc = load_scenario("fig2-mean", fmu_dir, {"scenario.stop_time": "0.002"})
    master = Master(sc, None)
    taken = _watched(master)
    master.run()
    assert len(taken) == 1 and isinstance(taken[0], NativeLoop)
    # a test signal (orchestrate margins) keeps the whole run in Python
    master = Master(sc, None, signals={"controller.exc_vy": np.zeros(sc.n_steps + 1)})
    taken = _watched(master)
    master.run()
    assert taken == [None]


def test_a_failing_call_in_the_c_loop_is_reported_as_in_python(fmu_dir: Path, test_fmus: dict[str, Path],  # noqa: F811
                                                              tmp_path: Path) -> None:
    raw = _plant_and_source(test_fmus, stop_time=0.1)
    raw["fmus"]["source"]["parameters"]["fail_time"] = 0.05
    raw["record"] = {"variables": ["plant.Y", "plant.F_dist_y", "source.F_dist_y", "source.last_t"]}  # all Real
    errors, kept = [], []
    for native in (True, False):
        sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
        master = Master(sc, tmp_path / str(native), native=native)
        taken = _watched(master)
        with pytest.raises(FmuCallError) as info:
            master.run()
        assert isinstance(taken[0], NativeLoop) == native
        errors.append((str(info.value), info.value.instance, info.value.time, info.value.status))
        res = info.value.result
        assert res is not None and res.csv_path is not None and res.n_steps == 50
        kept.append(res.csv_path.read_bytes())
    assert errors[0] == errors[1]
    assert "fmi2DoStep" in errors[0][0] and errors[0][1:] == ("source", 0.05, 2)
    assert kept[0] == kept[1] and kept[0].count(b"\n") == round(0.05 / H) + 2     # header, t = 0 .. 0.05
