"""``orchestrate bench`` runs and reports what the benchmark promises (no timing is asserted)."""
from __future__ import annotations

import json
from pathlib import Path

from orchestrator.paper.bench import format_table, run_benchmarks, write_json


def test_bench_reports_every_measurement(fmu_dir: Path, tmp_path: Path) -> None:
    res = run_benchmarks(fmu_dir, samples=50, repeats=1, loop_seconds=0.05)
    assert {(c["mode"], c["n_sub"]) for c in res["controller"]} == {
        ("current", 1), ("current", 11), ("voltage", 2), ("voltage", 11)}
    for c in res["controller"]:
        for key in ("compute", "fmu_doStep"):
            st = c[key]
            assert st["n"] >= 50 and 0.0 < st["median_us"] <= st["p99_us"] <= st["max_us"]
    assert res["plant"]["position_error_vs_reference_m"] < 1e-9          # below 1 nm
    for loop in res["closed_loop"]:
        assert loop["simulated_s"] >= 0.05
        assert abs(sum(loop["share"].values()) - 1.0) < 1e-9
        assert loop["fmi_over_in_process"] > 0.0 and loop["real_time_factor"] > 0.0
        ps = loop["per_step_us"]
        assert 0.0 < ps["master"] < ps["fmi_loop"]
        # the per-step figures are the loop totals over the steps
        steps = round(loop["simulated_s"] / loop["step_size_s"])
        assert abs(ps["fmi_loop"] * steps * 1e-6 - loop["fmi_loop_wall_s"]) < 1e-9
        assert abs(ps["in_process"] / ps["fmi_loop"] * loop["fmi_over_in_process"] - 1.0) < 1e-9
    cold = res["cold_start"]
    assert [c["mode"] for c in cold["fmpy"]] == ["current", "voltage"]
    for c in cold["fmpy"]:
        parts = ("import_s", "extract_s", "instantiate_s", "initialize_s")
        assert c["total_s"] >= sum(c[k] for k in parts) > 0.0 and c["first_step_s"] > 0.0
        assert c["compiled"] == 0 and c["kernels"]["shipped_hits"] > 0      # the FMUs' own kernels
    for c in cold["c_host"]:
        assert c["total_s"] > 0.0 and not c["compiled_into_user_cache"]
    table = format_table(res)
    assert "fig2-mean" in table and "fig4" in table and "compiled kernels: on" in table
    assert "of which master" in table and "cold start" in table
    out = write_json(res, tmp_path / "bench.json")
    assert json.loads(out.read_text())["plant"]["position_error_vs_reference_m"] == \
        res["plant"]["position_error_vs_reference_m"]
