"""Command line interface ``orchestrate``."""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Sequence

__all__ = ["main"]

log = logging.getLogger("orchestrator")


def _cmd_build(args: argparse.Namespace) -> int:
    from .fmu_build.build import build_fmus, default_build_dir, default_fmi3_build_dir
    from .results import check_writable_dir

    default = default_fmi3_build_dir() if args.fmi3 else default_build_dir()
    out = check_writable_dir(Path(args.out) if args.out else default,
                             "--out" if args.out else "the FMU folder")
    for path in build_fmus(out, args.fmu or None, portable=args.portable,
                           build_site_packages=args.build_site_packages, fmi3=args.fmi3):
        print(path)
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from .fmu_build.handoff import check_fmu

    failed = 0
    for fmu in args.fmu:
        report = check_fmu(fmu, args.python)
        print(report.summary())
        failed += not report.ok
    if failed:
        print(f"orchestrate: {failed} of {len(args.fmu)} FMU(s) need more than the Python runtime "
              "or are invalid (see above)", file=sys.stderr)
    return 1 if failed else 0


def _describe(path: Path, table: str) -> str:
    """The ``description`` of the ``[table]`` of a TOML file (a note if unreadable)."""
    import tomllib

    try:
        with path.open("rb") as f:
            section = tomllib.load(f).get(table, {})
        return str(section.get("description", "")) if isinstance(section, dict) else ""
    except (OSError, tomllib.TOMLDecodeError) as exc:
        return f"(unreadable: {exc})"


def _cmd_list(args: argparse.Namespace) -> int:
    from .scenario import builtin_scenarios
    from .sweep import builtin_sweeps

    scenarios, sweeps = builtin_scenarios(), builtin_sweeps()
    width = max((len(n) for n in (*scenarios, *sweeps)), default=0)
    print("scenarios (orchestrate run NAME):")
    for name, path in scenarios.items():
        print(f"  {name:<{width}}  {_describe(path, 'scenario')}".rstrip())
    print("sweeps (orchestrate sweep NAME):")
    for name, path in sweeps.items():
        print(f"  {name:<{width}}  {_describe(path, 'sweep')}".rstrip())
    return 0


def _parse_sets(items: Sequence[str]) -> dict[str, str]:
    from .errors import ScenarioError

    out: dict[str, str] = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise ScenarioError(f"--set {item!r}: expected NAME=VALUE, e.g. plant.Y_0=-1e-4")
        out[name.strip()] = value.strip()
    return out


class _Progress:
    """Progress of one run on stderr (:class:`orchestrator.progress.ProgressBar`: a tqdm bar on a
    terminal after half a second, progress lines in logs and pipes)."""

    def __init__(self, label: str) -> None:
        self._label = label
        self._bar = None
        self._start = time.perf_counter()    # the run's time from here: start-up included

    def __call__(self, k: int, total: int) -> None:
        if self._bar is None:
            from .progress import ProgressBar

            self._bar = ProgressBar(total, "step", self._label, tqdm_options={"delay": 0.5},
                                    start=self._start)
        self._bar.update(k - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _ensure_fmus(fmu_dir_arg: str | None) -> Path:
    """The FMU folder; the default one is (re)built where FMUs are missing or stale."""
    from .fmu_build.build import build_fmus, default_build_dir, stale_fmus

    fmu_dir = Path(fmu_dir_arg) if fmu_dir_arg else default_build_dir()
    if fmu_dir_arg is None:
        stale = stale_fmus(fmu_dir)
        if stale:
            log.info("FMU(s) %s missing or older than the sources in %s: building them",
                     ", ".join(stale), fmu_dir)
            build_fmus(fmu_dir, stale)
    return fmu_dir


def _run_one(name: str, out: Path, fmu_dir: Path, overrides: dict[str, str]):
    """:func:`orchestrator.paper.analysis.run_and_analyse` with a progress bar on stderr."""
    from .paper.analysis import run_and_analyse

    bars: list[_Progress] = []

    def progress_for(label: str) -> _Progress:
        bars.append(_Progress(label))
        return bars[-1]

    try:
        return run_and_analyse(name, out, fmu_dir, overrides, progress_for=progress_for)
    finally:
        for bar in bars:
            bar.close()


_RUN_FILE_ORDER = (".csv", ".units.csv", ".mat", ".scenario.toml", ".provenance.json", ".metrics.json", ".png")


def _run_files(run) -> list[Path]:  # an AnalysedRun
    """Every file of a run's result folder (docs/usage.md, "What a run writes"), CSV first."""
    csv = run.result.csv_path
    if csv is None:
        return []
    folder, name = csv.parent, csv.name[: -len(".csv")]

    def rank(p: Path) -> tuple[int, str]:
        suffix = p.name[len(name):] if p.name.startswith(name) else p.name
        return (_RUN_FILE_ORDER.index(suffix) if suffix in _RUN_FILE_ORDER else len(_RUN_FILE_ORDER), p.name)

    return sorted((p for p in folder.iterdir() if p.is_file()), key=rank)


def _cmd_run(args: argparse.Namespace) -> int:
    from .results import check_writable_dir

    overrides = _parse_sets(args.set)
    out = check_writable_dir(Path(args.out))
    fmu_dir = _ensure_fmus(args.fmu_dir)
    run = _run_one(args.scenario, out, fmu_dir, overrides)
    for path in _run_files(run):
        print(path)
    # the last line: the run's status (orchestrator/status.py) and its key metrics; exit status
    # 1 unless ok
    from .paper.report import result_summary

    print(result_summary(run))
    return 0 if run.status.ok else 1


def _cmd_report(args: argparse.Namespace) -> int:
    from .paper.report import redraw_paper_report

    print(redraw_paper_report(Path(args.run_dir), _ensure_fmus(args.fmu_dir)))
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from .provenance import replot

    print(replot(Path(args.run_dir)))
    return 0


class _VersionAction(argparse.Action):
    """``--version``: print :func:`orchestrator.provenance.version_text` and exit (git is only
    asked when the option is given)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0,
                         help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        from .provenance import version_text

        sys.stdout.write(version_text() + "\n")  # on stdout, as argparse's own version action
        parser.exit()


def _cmd_bench(args: argparse.Namespace) -> int:
    from .errors import ScenarioError
    from .paper.bench import README_BEGIN, format_table, run_benchmarks, update_readme, write_json
    from .results import check_writable_file

    if args.json:  # before the benchmark, not after it
        check_writable_file(Path(args.json), "--json")
    if args.readme and README_BEGIN not in (Path(args.readme).read_text() if Path(args.readme).is_file() else ""):
        raise ScenarioError(f"--readme {args.readme}: no line {README_BEGIN!r} to write the table after")
    fmu_dir = _ensure_fmus(args.fmu_dir)
    res = run_benchmarks(fmu_dir, samples=args.samples, repeats=args.repeats,
                         progress=lambda what: log.info("benchmark: %s", what))
    print(format_table(res))
    if args.json:
        print(write_json(res, Path(args.json)))
    if args.readme:
        print(update_readme(res, Path(args.readme)))
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from .paper.analysis import VARIANT_RUNS, load_run
    from .paper.report import FAULT_SCENARIOS, PAPER_SCENARIOS, write_paper_report
    from .results import check_writable_dir

    out = check_writable_dir(Path(args.out))
    fmu_dir = _ensure_fmus(args.fmu_dir)
    names = PAPER_SCENARIOS + tuple(VARIANT_RUNS) + (() if args.no_robustness else FAULT_SCENARIOS)
    for name in names:  # every scenario checked before the first runs
        load_run(name, fmu_dir)
    runs = {}
    for name in names:
        log.info("running %s", name)
        runs[name] = _run_one(name, out, fmu_dir, {})
    extra = []
    if not args.no_studies:
        from .paper.studies import run_studies

        level = max(logging.getLogger().getEffectiveLevel(), logging.WARNING)
        extra.append(run_studies(out, fmu_dir, log_level=level).section)
    if not args.no_pid_comparison:
        from .paper.pid_comparison import run_pid_comparison

        extra.append(run_pid_comparison(out, fmu_dir).section)
    if not args.no_unbalance:
        from .paper.unbalance import unbalance_section

        extra.append(unbalance_section(out, fmu_dir))
    if not args.no_plant_options:
        from .paper.plant_options import plant_options_section

        extra.append(plant_options_section(out, fmu_dir))
    if not args.no_margins:
        from .paper.margins_report import margins_section

        extra.append(margins_section(out, fmu_dir))
    report = write_paper_report(runs, out, extra_sections=extra)
    print(report)
    return 0


def _cmd_margins(args: argparse.Namespace) -> int:
    from .paper.margins import run_margins
    from .results import check_writable_dir

    out = check_writable_dir(Path(args.out))
    result, paths = run_margins(args.scenario, out, _ensure_fmus(args.fmu_dir), speeds=args.speeds,
                                axes=args.axes, amplitudes=args.amplitudes, settle=args.settle,
                                periods=args.periods, overrides=_parse_sets(args.set), progress_for=_Progress)
    from .paper.margins import markdown_table

    print(markdown_table(result))
    for path in paths.values():
        print(path)
    return 0


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .results import check_writable_dir
    from .status import expected_outcomes
    from .sweep import check_scheduler, load_sweep, run_sweep

    out = check_writable_dir(Path(args.out))
    if args.scheduler is not None:  # before building FMUs or loading anything
        check_scheduler(args.scheduler)
    fmu_dir = _ensure_fmus(args.fmu_dir)
    sweep = load_sweep(args.spec, fmu_dir)
    level = logging.getLogger().getEffectiveLevel()
    from .paper.clearance import clearance_warnings

    res = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler,
                    retry_failed=args.retry_failed, log_level=max(level, logging.WARNING),
                    checks=(clearance_warnings,))
    log.info("sweep %s: %d run(s) done (%.2f runs/s on %s), %d skipped; %s", sweep.name,
             res.ran, res.runs_per_second, res.backend, res.skipped, res.summary())
    print(res.table)
    from .plots import plot_sweep, sweep_axis_labels

    # the swept metrics vs the parameters, next to the table
    units, names = sweep_axis_labels(sweep.variables, sweep.targets, sweep.fmus)
    figure = plot_sweep(res.rows, sweep.variables, res.table.with_suffix(".png"),
                        title=f"{sweep.description or sweep.name} ({res.summary()})",
                        summary=list(sweep.summary), variable_units=units, value_names=names)
    if figure is not None:
        print(figure)
    # the last line: the counts; exit status 1 if a row is not ok, unless the base scenario's
    # [metrics] expect (already reported as ok, orchestrator/status.py) or the sweep's [expect]
    # (orchestrator/sweep/spec.py) declares its outcome expected
    base_expected = expected_outcomes(sweep.base_raw.get("metrics") or {})
    expected_of = {p.run_id: p.expected | base_expected for p in sweep.points}
    bad = sum(1 for r in res.rows
              if r.get("status") != "ok" and r.get("status") not in expected_of.get(r["run_id"], base_expected))
    if bad:
        print(f"orchestrate: sweep {sweep.name}: {bad} of {len(res.rows)} run(s) not ok "
              f"({res.summary()}); see the status and error columns of {res.table}",
              file=sys.stderr)
        return 1
    why = f"; {sweep.expect_why}" if res.expected and sweep.expect_why else ""
    print(f"sweep {sweep.name}: {res.summary()}{why}")
    return 0


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from .results import check_writable_file
    from .scenario import load_scenario
    from .ssp import export_ssp

    check_writable_file(Path(args.output), "-o")      # before building or loading anything
    scenario = load_scenario(args.scenario, _ensure_fmus(args.fmu_dir), _parse_sets(args.set))
    print(export_ssp(scenario, Path(args.output)))
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="orchestrate",
        description="Build and co-simulate the FMUs of the levitated-shaft project.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the project's version (and git commit) and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build all FMUs (default into the checkout's build/fmu, or the user cache "
                                       "~/.cache/maglev-shaft-fmi/fmu/<version> when installed)")
    p.add_argument("--out", help="output folder for the .fmu files")
    p.add_argument("--fmu", action="append", help="build only this FMU (repeatable)")
    p.add_argument("--portable", action="store_true",
                   help="bundle numpy, numba and llvmlite: the FMUs then need only the Python "
                        "runtime they were built for (larger files; docs/importing.md)")
    p.add_argument("--build-site-packages", action="store_true",
                   help="let the FMUs import from this environment's site-packages where they are "
                        "safe (after the host's own packages; a recorded path is a risk where "
                        "others can create it: docs/importing.md)")
    p.add_argument("--fmi3", action="store_true",
                   help="build the FMI 3.0 co-simulation variants instead (default into build/fmu3 "
                        "next to the FMI 2.0 folder; docs/importing.md section 8)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "check", help="check FMUs before handing them over (valid; runs with the Python runtime alone?)",
        description="Validates each FMU and runs it (10 steps) in an isolated process of the Python "
                    "runtime with nothing but its standard library importable (python -I -S); exit "
                    "status 1 if any FMU fails (see orchestrator/fmu_build/handoff.py).")
    p.add_argument("fmu", nargs="+", help=".fmu files")
    p.add_argument("--python", default=None,
                   help="the Python runtime to try (default: this interpreter's base executable)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("list", help="list the built-in scenarios and sweeps")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser(
        "run", help="run a scenario (built-in name or path to a .toml file); exit status 1 unless "
               "the run's status is ok",
        description="Co-simulate a scenario; writes <out>/<name>/<name>.csv and .mat, and next "
                    "to them <name>.scenario.toml (the scenario as it ran, --set included; run "
                    "it again with `orchestrate run`), <name>.units.csv (unit of every column) "
                    "and <name>.provenance.json (version, FMU GUIDs and hashes). The folder is "
                    "replaced only by a complete run; a failed or interrupted one keeps its rows "
                    "in <out>/<name>.incomplete/ (docs/usage.md, 'What a run writes').")
    p.add_argument("scenario", help="built-in scenario name (see `orchestrate list`) or a .toml file")
    p.add_argument("--out", default="results", help="output folder (default: ./results)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files (default: the checkout's build/fmu, or "
                        "~/.cache/maglev-shaft-fmi/fmu/<version> when installed; (re)built there if "
                        "missing or older than the sources)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a start value, instance.name=VALUE, or scenario.stop_time=VALUE "
                        "(repeatable)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "plot", help="redraw a run's PNG from its saved results (no simulation)",
        description="Reads <RUN_DIR>/<name>.csv, .units.csv, .scenario.toml and .provenance.json "
                    "(written by `orchestrate run` and `orchestrate paper`) and writes "
                    "<RUN_DIR>/<name>.png again with the scenario's [plot] layout.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run's result folder, e.g. results/fig2")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser(
        "report", help="redraw the paper report from saved results (no simulation)",
        description="Reads the runs that `orchestrate paper` saved in RUN_DIR (each <name>/ with its "
                    "CSV, scenario, metrics and provenance), redraws their PNGs and writes "
                    "RUN_DIR/report.md again; the studies section comes from the tables in "
                    "RUN_DIR/studies when present.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="the output folder of `orchestrate paper`, e.g. results")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files the saved scenarios name (default: the checkout's "
                        "build/fmu or the user cache)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser(
        "bench", help="measure controller, plant and closed-loop cost (a benchmark, not a test)",
        description="Controller doStep at a sample (n_sub 1 and 11, current and voltage), plant doStep per "
                    "1 ms and its accuracy, closed loops through the master and in process.")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--samples", type=int, default=2000, help="controller samples per case (default 2000)")
    p.add_argument("--repeats", type=int, default=3, help="closed-loop repetitions, best kept (default 3)")
    p.add_argument("--readme", default=None, metavar="README.md",
                   help="write the summary table into this file, between its lines "
                        "'<!-- orchestrate bench --readme: begin ... -->' and '... end -->' (the README's table)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files (default: the checkout's build/fmu or the user cache, "
                        "(re)built there if needed)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser(
        "paper", help="run the paper's scenarios (Figs. 2-4) and write a Markdown report",
        description="Runs fig2, fig2-mean, fig2-quasi, fig3-mean, fig3-quasi and fig4, and the fault "
                    "scenarios, and compares the flatness controller with the PID baseline on Figs. 2 "
                    "and 3; writes <out>/report.md with the figures, metrics and checks.")
    p.add_argument("--out", default="results", help="output folder (default: ./results)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files (default: the checkout's build/fmu or the user cache, "
                        "(re)built there if needed)")
    p.add_argument("--no-robustness", action="store_true",
                   help="skip the fault scenarios (robustness section of the report)")
    p.add_argument("--no-studies", action="store_true",
                   help="skip the parameter studies (Ta and model-mismatch sweeps, about a minute "
                        "on 2 cores; their tables in <out>/studies are reused when present)")
    p.add_argument("--no-pid-comparison", action="store_true",
                   help="skip the comparison with the PID baseline ShaftControllerPID (Figs. 2 and 3 "
                        "and hover at rest with both controllers, orchestrator/paper/pid_comparison.py)")
    p.add_argument("--no-unbalance", action="store_true",
                   help="skip the unbalance study (synchronous disturbance estimation: 18 runs in "
                        "<out>/unbalance)")
    p.add_argument("--no-plant-options", action="store_true",
                   help="skip the study of the controllers on a plant with actuators and sensors as they are "
                        "(amplifier, sensors, runout, eddy currents, saturation: 72 short runs)")
    p.add_argument("--no-margins", action="store_true",
                   help="skip the ISO 14839-3 stability margins of the four controllers and the margin study "
                        "(orchestrator/paper/margins_report.py, several minutes)")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser(
        "margins", help="measure the sensitivity function per bearing axis (ISO 14839-3 stability margins)",
        description="Injects a multisine at the controller's output of each bearing axis (vy, vz, hy, hz, x) "
                    "in turn, at hover and each spin speed, through the scenario's FMUs; writes "
                    "<out>/margins-<name>/sensitivity.csv, margins.json, margins.md and sensitivity.png "
                    "(docs/design.md section 11).")
    p.add_argument("scenario", help="built-in scenario name or a .toml file (its plant and controller FMUs and "
                                    "parameters; trajectory, initial offsets and events are replaced by hover)")
    p.add_argument("--out", default="results", help="output folder (default: ./results)")
    p.add_argument("--fmu-dir", default=None, help="folder of the .fmu files (default as for `run`)")
    p.add_argument("--speeds", type=_floats, default=[0.0, 500.0, 3000.0], metavar="W1,W2,...",
                   help="spin speeds in rad/s (default 0,500,3000)")
    p.add_argument("--axes", type=lambda s: [a.strip() for a in s.split(",") if a.strip()],
                   default=["vy", "vz", "hy", "hz", "x"], metavar="AX,...", help="bearing axes (default all five)")
    p.add_argument("--amplitudes", type=_floats, default=[2.0, 1.0], metavar="A1,A2,...",
                   help="peaks of the multisine (N at a force injection; the first is reported, the others "
                        "check linearity; default 2,1)")
    p.add_argument("--settle", type=float, default=0.2, help="settling time before each record in s (default 0.2)")
    p.add_argument("--periods", type=int, default=1,
                   help="whole periods of the multisine (1 s each) recorded per axis (default 1)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a start value, e.g. controller.s0=600 (repeatable)")
    p.set_defaults(func=_cmd_margins)

    p = sub.add_parser(
        "sweep", help="run a parameter sweep (built-in name or .toml file) in parallel",
        description="Runs every point of a sweep file (grid and/or random samples over any "
                    "instance.parameter, see orchestrator/sweep.py) on a local pool of spawned "
                    "processes or on a Dask cluster; writes <out>/<name>/<name>.csv, one row per "
                    "run, and skips the runs already in it; exit status 1 if a row is not ok.")
    p.add_argument("spec", help="built-in sweep name (orchestrator/sweeps/) or a .toml file")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: the CPUs; 0: in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on this Dask distributed scheduler, e.g. tcp://host:8786 (it runs our "
                            "code and its results are unpickled here: trust it like a login)")
    p.add_argument("--out", default="results", help="output folder (default: ./results)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files (default: the checkout's build/fmu or the user cache, "
                        "(re)built there if needed)")
    p.add_argument("--retry-failed", action="store_true",
                   help="re-run the runs whose row says failed or crashed")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "export-ssp", help="write a scenario as an SSP 1.0 archive (for OMSimulator, libcosim, ...)",
        description="Writes SystemStructure.ssd (components, connectors with units, connections, "
                    "start values) and the scenario's FMUs under resources/ (see orchestrator/ssp.py).")
    p.add_argument("scenario", help="built-in scenario name or a .toml file")
    p.add_argument("-o", "--output", required=True, metavar="FILE.ssp", help="the archive to write")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the .fmu files (default: the checkout's build/fmu or the user cache, "
                        "(re)built there if needed)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a start value or scenario.stop_time (repeatable)")
    p.set_defaults(func=_cmd_export_ssp)
    return parser


def _wrote_since(args: argparse.Namespace, started: float) -> bool:
    """True if a file under the command's output (``--out``, ``-o``, ``--json``, RUN_DIR) was
    written since ``started`` (an interrupt during start-up, or while the FMUs are built,
    leaves nothing)."""
    roots = [Path(v) for v in (getattr(args, n, None) for n in ("out", "output", "json", "run_dir")) if v]
    if args.command == "build" and not args.out:
        from .fmu_build.build import default_build_dir, default_fmi3_build_dir

        roots.append(default_fmi3_build_dir() if getattr(args, "fmi3", False) else default_build_dir())
    for root in roots:
        paths = [root] if root.is_file() else root.rglob("*") if root.is_dir() else []
        for p in paths:
            try:
                if p.stat().st_mtime >= started - 1.0:
                    return True
            except OSError:
                continue
    return False


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    from .progress import TqdmLoggingHandler

    handler = TqdmLoggingHandler()          # log lines above a progress bar, not through it
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, handlers=[handler])
    for noisy in ("matplotlib", "PIL"):     # -v: no font-manager or PNG-chunk debug lines
        logging.getLogger(noisy).setLevel(logging.WARNING)
    from .errors import Interrupted

    started = time.time()

    def terminate(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    # SIGTERM like Ctrl-C: the exception unwinds (sweep workers stopped, tables compacted,
    # results so far written); the master turns both signals into flags while it steps FMUs
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if main_thread else None
    # a process started in the background (`cmd &` in a script, nohup) inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: Ctrl-C, or SIGINT sent to the
    # process group, would leave the command (and a sweep's workers) running. SIGINT is
    # handled as documented whatever disposition was inherited.
    previous_int = None
    if main_thread and signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return int(args.func(args))
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        kept = ("results written so far are kept" if _wrote_since(args, started)
                else "nothing was written")
        print(f"orchestrate: interrupted by {signal.Signals(signum).name}; {kept}", file=sys.stderr)
        return 128 + int(signum)            # 130 for SIGINT (Ctrl-C), 143 for SIGTERM
    except (ValueError, RuntimeError, OSError) as exc:
        log.debug("failure", exc_info=True)
        print(f"orchestrate: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
            if previous_int is not None:
                signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
