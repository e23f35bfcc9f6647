"""The vendor plant against ours: the same scenario on ``vendor/AcmeShaft.fmu`` and on
``ShaftPlantCurrent``, and the largest difference of every recorded signal.

``acme-step.toml`` (docs/importing.md section 6) maps the vendor's µm, mA and rpm onto our
names and SI units; both plants run the project's one shaft model, so the mapped loop must
give our own plant's trajectory up to rounding.  Prints, per recorded signal, the largest
absolute difference in the scenario's units, and exits with status 1 if ``plant.Y`` differs
by more than ``--tolerance`` (default 5 nm, what the tests require)::

    python examples/vendor_plant/build_vendor_fmu.py     # once
    python examples/vendor_plant/compare_plants.py [--fmu-dir DIR]
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "acme-step.toml"


def compare(fmu_dir: Path | None = None, scenario: Path = SCENARIO) -> dict[str, float]:
    """Run ``scenario`` on its (vendor) plant and on ``ShaftPlantCurrent``; returns the largest
    absolute difference of each recorded column (scenario units)."""
    from orchestrator.fmu_build.build import default_build_dir
    from orchestrator.master import run_scenario
    from orchestrator.scenario import load_scenario, scenario_from_dict

    fmu_dir = fmu_dir or default_build_dir()
    vendor = run_scenario(load_scenario(scenario, fmu_dir))
    raw = tomllib.loads(scenario.read_text(encoding="utf-8"))
    y0 = raw["fmus"]["plant"].get("parameters", {}).get("Y_0", 0.0)
    raw["fmus"]["plant"] = {"fmu": "ShaftPlantCurrent", "parameters": {"Y_0": y0},
                            "unconnected": ["F_dist_*"]}
    ours = run_scenario(scenario_from_dict(raw, base_dir=scenario.parent, fmu_dir=fmu_dir,
                                           label=scenario.name))
    return {c: float(np.max(np.abs(np.asarray(vendor.data[c]) - np.asarray(ours.data[c]))))
            for c in vendor.data if c != "time"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--fmu-dir", type=Path, default=None,
                    help="folder of our FMUs (default: build/fmu of this checkout)")
    ap.add_argument("--tolerance", type=float, default=5e-9, help="largest |dY| accepted [m] (default 5e-9)")
    args = ap.parse_args(argv)
    vendor_fmu = HERE / "vendor" / "AcmeShaft.fmu"
    if not vendor_fmu.is_file():
        print(f"compare_plants: error: {vendor_fmu} not found; build it with "
              f"python {HERE / 'build_vendor_fmu.py'}", file=sys.stderr)
        return 2
    diffs = compare(args.fmu_dir)
    width = max(len(c) for c in diffs)
    for column, d in diffs.items():
        print(f"  {column:<{width}}  max |vendor - ours| = {d:.3g}")
    dy = diffs["plant.Y"]
    print(f"vendor plant vs ShaftPlantCurrent: max |dY| = {dy:.3g} m "
          f"({'within' if dy <= args.tolerance else 'ABOVE'} {args.tolerance:g} m)")
    return 0 if dy <= args.tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
