"""``orchestrate bench`` runs and reports what the benchmark promises (no timing is asserted)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from orchestrator.paper.bench import (
    README_BEGIN,
    README_END,
    format_readme,
    format_table,
    run_benchmarks,
    update_readme,
    write_json,
)

README = Path(__file__).resolve().parents[2] / "README.md"


def test_bench_reports_every_measurement(fmu_dir: Path, tmp_path: Path) -> None:
    res = run_benchmarks(fmu_dir, samples=50, repeats=1, loop_seconds=0.05)
    assert {(c["mode"], c["n_sub"]) for c in res["controller"]} == {
        ("current", 1), ("current", 11), ("voltage", 2), ("voltage", 11)}
    for c in res["controller"]:
        for key in ("compute", "fmu_doStep", "fmu_doStep_between_samples"):
            st = c[key]
            assert st["n"] >= 50 and 0.0 < st["median_us"] <= st["p99_us"] <= st["max_us"]
    assert res["plant"]["position_error_vs_reference_m"] < 1e-9          # below 1 nm
    assert sorted((c["scenario"], c["master_loop"]) for c in res["closed_loop"]) == [
        ("fig2-mean", "C"), ("fig2-mean", "Python"), ("fig4", "C"), ("fig4", "Python")]
    paths = res["fmi_paths"]
    assert "c_host_error" not in paths, paths.get("c_host_error")
    for host in ("fmpy", "c_host"):
        assert sorted((r["scenario"], r["compiled_path"]) for r in paths[host]) == [
            ("fig2-mean", False), ("fig2-mean", True), ("fig4", False), ("fig4", True)]
        assert all(r["per_step_us"] > 0.0 for r in paths[host])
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
    assert "master loop" in table and "plain FMPy FMU2Slave" in table and "C host tests/c_host" in table
    # the README's table: written between the two lines, from this run, with its machine and date
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{README_BEGIN}\nold\n{README_END}\nafter\n")
    update_readme(res, readme)
    text = readme.read_text()
    assert text == f"# x\n\n{README_BEGIN}\n{format_readme(res)}\n{README_END}\nafter\n"
    assert res["date"] in text and res["machine"]["platform"] in text and "C loop / Python loop" in text
    readme.write_text("no block")
    with pytest.raises(ValueError, match="no block between"):
        update_readme(res, readme)
    out = write_json(res, tmp_path / "bench.json")
    assert json.loads(out.read_text())["plant"]["position_error_vs_reference_m"] == \
        res["plant"]["position_error_vs_reference_m"]


def test_the_readme_table_is_the_generated_one() -> None:
    """The README's benchmark block is what ``orchestrate bench --readme`` writes (not edited by hand)."""
    text = README.read_text()
    block = text[text.index(README_BEGIN) + len(README_BEGIN):text.index(README_END)].strip().splitlines()
    assert block[0].startswith("| One `orchestrate bench` run, ") and block[1] == "|---|---|"
    assert any("C loop / Python loop" in line for line in block) and len(block) >= 10
