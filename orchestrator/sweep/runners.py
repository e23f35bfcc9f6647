"""Running the points of a sweep: in this process, on a local pool of worker processes or on Dask.

* ``workers = N >= 1``: a local pool of ``N`` *spawned* worker processes, kept for the
  whole sweep.  Never forked: the calling process may have loaded FMUs (``orchestrate
  paper`` has), and PythonFMU's embedded interpreter state must not be inherited.  Each
  worker imports the FMUs' Python model once and reuses its interpreter and the FMU files;
  every run instantiates fresh FMU instances through :func:`~orchestrator.master.run_scenario`
  (a PythonFMU instance must not be used after ``fmi2Fatal``, so no instance is reset and
  reused).  The workers get ``OPENBLAS_NUM_THREADS=1`` (and OMP/MKL, unless set), so that
  several workers do not oversubscribe the cores with BLAS threads.
* ``workers = 0``: in this process, one run after the other (debugging; BLAS keeps its
  threads here).
* ``scheduler``: a Dask distributed scheduler address (or a ``distributed.Client`` or a
  cluster object).  The FMU files are sent once to every worker (``scatter``, broadcast)
  and written to a private folder (``tempfile.mkdtemp``) in the worker's local directory on
  its first run; runs in one worker process are serialized (FMUs in one process share one
  interpreter).  A scheduler address is checked before anything starts: one that does not
  accept a connection within :data:`SCHEDULER_TIMEOUT` seconds is an error
  (:func:`check_scheduler`).  The scheduler and its workers must be trusted like a login on
  this machine: they run code sent by pickle and the rows they return are unpickled here.
* Interrupts: the local workers ignore SIGINT; when the sweep is interrupted (Ctrl-C,
  SIGTERM turned into :class:`~orchestrator.errors.Interrupted` by the CLI) it terminates
  them and compacts its table; a watchdog thread in every worker exits it when the sweep's
  process is gone (``kill -9``).
* Several processes may write one table: :class:`~orchestrator.sweep.table.Table` locks and
  merges.
"""
from __future__ import annotations

import atexit
import contextlib
import copy
import logging
import math
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import MasterError, SweepError
from ..schema import one_line
from .spec import RunPoint, Sweep, scenario_dict, sha256_hex
from .table import Table, flatten_metrics, table_path

if TYPE_CHECKING:
    from ..master import PreRunCheck

__all__ = ["SCHEDULER_TIMEOUT", "SweepResult", "check_scheduler", "execute_point", "run_sweep"]

log = logging.getLogger("orchestrator.sweep")

@dataclass
class _FmuFile:
    path: str
    sha256: str
    data: bytes | None = None


@dataclass
class _Job:
    """What a worker needs for every run of a sweep (sent once per worker)."""

    key: str
    base_raw: dict[str, Any]
    base_dir: str
    label: str
    fmus: dict[str, _FmuFile]          # instance -> file
    summary: dict[str, tuple[str, str]]
    local: dict[str, str] = field(default_factory=dict)   # instance -> path on this worker
    #: the master's pre-run checks of every run (module-level functions: they pickle by name)
    checks: tuple[PreRunCheck, ...] = ()


def _make_job(sweep: Sweep, ship: bool, checks: Sequence[PreRunCheck] = ()) -> _Job:
    files: dict[str, _FmuFile] = {}
    for inst, path in sweep.fmus.items():
        data = Path(path).read_bytes()
        files[inst] = _FmuFile(str(path), sha256_hex(data), data if ship else None)
    return _Job(key=sweep.fingerprint[:16], base_raw=copy.deepcopy(dict(sweep.base_raw)),
                base_dir=str(sweep.base.parent), label=sweep.base.name, fmus=files,
                summary=dict(sweep.summary), checks=tuple(checks))


#: Jobs known to this (worker) process, by key; runs in one process are serialized.
_JOBS: dict[str, _Job] = {}
_RUN_LOCK = threading.Lock()


def _private_folder(job: _Job) -> Path:
    """A new folder only this user can enter (``tempfile.mkdtemp``, mode 0700) for the FMU
    files of ``job``, in the Dask worker's local directory or the system temporary folder;
    removed when the process exits.  Never a predictable name that another user could plant
    first (a symlink there would redirect our writes)."""
    try:
        from distributed import get_worker

        root: str | None = get_worker().local_directory
    except (ImportError, ValueError):
        root = None
    folder = Path(tempfile.mkdtemp(prefix=f"maglev-sweep-{job.key}-", dir=root))
    atexit.register(shutil.rmtree, folder, True)
    return folder


def _write_private(path: Path, data: bytes) -> None:
    """Write a new file ``path`` (never through an existing file or symlink: O_EXCL, O_NOFOLLOW)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _materialize(job: _Job) -> _Job:
    """The job with its FMU files available locally (written once per process if shipped,
    into a private folder, see :func:`_private_folder`)."""
    known = _JOBS.get(job.key)
    if known is not None and known.local:
        return known
    local: dict[str, str] = {}
    folder: Path | None = None
    for inst, f in job.fmus.items():
        p = Path(f.path)
        if f.data is None:
            if not p.is_file():
                raise SweepError(f"FMU file {p} of instance {inst} not found on this worker")
            local[inst] = str(p)
            continue
        if folder is None:
            folder = _private_folder(job)
        dest = folder / f"{f.sha256[:16]}-{p.name}"
        if not dest.exists():       # two instances of one FMU file: written once
            tmp = dest.with_suffix(".part")
            _write_private(tmp, f.data)
            os.replace(tmp, dest)
        local[inst] = str(dest)
    ready = _Job(job.key, job.base_raw, job.base_dir, job.label,
                 {k: _FmuFile(v.path, v.sha256) for k, v in job.fmus.items()}, job.summary, local)
    _JOBS[job.key] = ready
    return ready


def _reduce(red: str, x: np.ndarray) -> float:
    if red == "max":
        return float(np.max(x))
    if red == "min":
        return float(np.min(x))
    if red == "mean":
        return float(np.mean(x))
    if red == "max_abs":
        return float(np.max(np.abs(x)))
    return float(x[-1])


def execute_point(job: _Job, point: RunPoint) -> dict[str, Any]:
    """Run one point of a sweep in this process; never raises for a failing run.

    Returns
    -------
    dict
        The table row: fixed columns, variables, settings, summary and flattened metrics.
    """
    from ..master import run_scenario
    from ..metrics import compute_metrics, validate_metrics_spec
    from ..scenario import scenario_from_dict
    from ..status import classify_run

    row: dict[str, Any] = {"run_id": point.run_id, "index": point.index, "status": "ok",
                           "error": "", "wall_time_s": None, "reached_time_s": None,
                           "n_steps": None}
    row.update(point.variables)
    row.update(point.settings)
    wall0 = time.perf_counter()
    with _RUN_LOCK:
        try:
            job = _materialize(job)
            raw = scenario_dict(job.base_raw, point.settings)
            for inst, path in job.local.items():
                raw["fmus"][inst]["fmu"] = path
            scenario = scenario_from_dict(raw, base_dir=job.base_dir, label=job.label)
            try:
                result = run_scenario(scenario, checks=job.checks)
            except MasterError as exc:
                if exc.result is not None:
                    row["reached_time_s"] = _nan_to_none(exc.result.reached_time)
                    row["n_steps"] = exc.result.n_steps
                raise
            row["reached_time_s"] = result.reached_time
            row["n_steps"] = result.n_steps
            for sname, (red, col) in job.summary.items():
                row[sname] = _reduce(red, np.asarray(result.data[col]))
            if scenario.metrics:
                validate_metrics_spec(scenario.metrics, list(result.data))
                row.update(flatten_metrics(compute_metrics(result.data, scenario.metrics)))
            status = classify_run(result.data, scenario.metrics, completed=result.completed)
            row["status"] = status.status
            if not status.ok:
                row["error"] = status.detail
        except Exception as exc:  # a failed run is a row
            row["status"] = "failed"
            row["error"] = f"{type(exc).__name__}: {one_line(str(exc))}"
            log.debug("run %s failed", point.run_id, exc_info=True)
    row["wall_time_s"] = time.perf_counter() - wall0
    return row


def _nan_to_none(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    sweep : Sweep
    table : Path
        The results table.
    rows : list[dict]
        One row per point of the sweep, in point order (finished earlier or now).
    ran, skipped, failed : int
        Runs done now, runs found in the table, rows (of this sweep) whose status is not ok.
    wall_time : float
        Wall-clock time of :func:`run_sweep` [s].
    runs_per_second : float
        ``ran / wall_time`` (start-up of the workers included).
    backend : str
    counts : dict[str, int]
        Rows (of this sweep) per status (:func:`orchestrator.status.count_statuses`).
    expected : dict[str, int]
        Rows that are not ok with an outcome the sweep's ``[expect]`` table declares for their
        point, per status.
    """

    sweep: Sweep
    table: Path
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: int
    wall_time: float
    runs_per_second: float
    backend: str
    counts: dict[str, int] = field(default_factory=dict)
    expected: dict[str, int] = field(default_factory=dict)

    @property
    def not_ok(self) -> int:
        """Rows whose status is not ok and not expected by the sweep's ``[expect]`` table."""
        return sum(n for s, n in self.counts.items() if s != "ok") - sum(self.expected.values())

    def summary(self) -> str:
        """The status counts as one line, e.g. ``"50 runs: 43 ok, 7 touchdown"``, with the
        expected ones: ``"16 runs: 15 ok, 1 touchdown (expected)"``."""
        from ..status import format_counts

        text = format_counts(self.counts)
        if self.expected:
            text += " (expected: " + ", ".join(
                f"{n} {s}" if n != self.counts.get(s) else s for s, n in self.expected.items()) + ")"
        return text


RowCallback = Callable[[dict[str, Any]], None]


_STARTED: Any = None


#: How often a local worker checks that the sweep's process is still alive [s].
_WATCHDOG_PERIOD = 0.5


def _watch_parent(parent: int) -> None:
    """Exit this worker as soon as ``parent`` (the sweep's process) is gone, whatever ended
    it (``kill -9`` included): a worker must never outlive its sweep."""
    while True:
        time.sleep(_WATCHDOG_PERIOD)
        if os.getppid() != parent:
            os._exit(1)


def _init_local_worker(job: _Job, log_level: int | None, started: Any, parent: int) -> None:
    global _STARTED
    _STARTED = started
    # Ctrl-C reaches the whole process group: the sweep's process stops the workers itself,
    # a worker must not turn the interrupt into a failed row
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), name="maglev-watchdog",
                     daemon=True).start()
    if log_level is not None:
        logging.basicConfig(level=log_level,
                            format="%(levelname)s %(name)s [worker %(process)d]: %(message)s")
        if log_level > logging.DEBUG:
            logging.getLogger("orchestrator.fmu").setLevel(logging.CRITICAL)
    _materialize(job)


#: ``runner(job, point) -> row``: what a worker does with a point (:func:`execute_point`).
Runner = Callable[[_Job, RunPoint], dict[str, Any]]


def _local_task(key: str, point: RunPoint, runner: Runner) -> dict[str, Any]:
    if _STARTED is not None:
        _STARTED.put(point.run_id)     # SimpleQueue: written before the run starts
    return runner(_JOBS[key], point)


def _crash_row(point: RunPoint, message: str) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": point.run_id, "index": point.index, "status": "crashed",
                           "error": message, "wall_time_s": None, "reached_time_s": None,
                           "n_steps": None}
    row.update(point.variables)
    row.update(point.settings)
    return row


#: Set to 1 (unless already set) in the environment of spawned workers: several processes
#: with multi-threaded OpenBLAS on few cores slowed the metrics (np.dot) down 5-20 times.
_SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _worker_environment() -> Any:
    """Environment inherited by the worker processes spawned inside the ``with`` block.

    SIGINT is ignored while they are spawned: an ignored signal stays ignored across the
    ``exec`` of a spawned process, so a Ctrl-C that reaches the process group while a worker
    still imports (before its initializer runs) does not print a KeyboardInterrupt traceback
    there; the sweep's process stops the workers itself."""
    import signal
    import threading

    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
    for k in _SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main and previous is not None:
            signal.signal(signal.SIGINT, previous)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes (SIGTERM, then SIGKILL after 5 s)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(5.0)
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)


def _run_pool(job: _Job, points: list[RunPoint], workers: int, on_row: RowCallback,
              log_level: int | None, runner: Runner = execute_point) -> None:
    """Run on ``workers`` spawned processes; a point that kills its worker becomes a row.

    When a worker process dies, the pool breaks: the runs that had started and not
    finished are re-run one at a time in a fresh one-worker pool (so the culprit is known
    for sure: it becomes a ``crashed`` row), then the others go on in a fresh pool.
    """
    ctx = multiprocessing.get_context("spawn")
    todo = list(points)
    suspects: list[RunPoint] = []
    while todo or suspects:
        if suspects:
            batch, n, isolate = [suspects.pop(0)], 1, True
        else:
            batch, n, isolate = todo, min(workers, len(todo)), False
            todo = []
        started_q = ctx.SimpleQueue()
        pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_local_worker,
                                   initargs=(job, log_level, started_q, os.getpid()))
        recorded: set[str] = set()
        try:
            with _worker_environment():      # the workers are spawned by the submits
                futures = {pool.submit(_local_task, job.key, p, runner): p for p in batch}
            pending = set(futures)
            broken = False
            while pending and not broken:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    on_row(row)
                    recorded.add(futures[fut].run_id)
            if not broken:
                continue
            for fut, p in futures.items():   # finished before the break was noticed
                if p.run_id not in recorded and fut.done() and not fut.cancelled() \
                        and fut.exception() is None:
                    on_row(fut.result())
                    recorded.add(p.run_id)
            started: set[str] = set()
            while not started_q.empty():
                started.add(started_q.get())
            unfinished = [p for p in batch if p.run_id not in recorded]
            if isolate:
                p = unfinished[0]
                log.warning("run %s (index %d) killed its worker process", p.run_id, p.index)
                on_row(_crash_row(p, "the worker process died during this run (a crash in an "
                                     "FMU or the master)"))
                continue
            hit = [p for p in unfinished if p.run_id in started]
            if not hit:
                raise SweepError("the local worker processes died before starting a run "
                                 "(run with -v to see their log)")
            log.warning("a worker process died; re-running %d suspect run(s) one at a time",
                        len(hit))
            suspects.extend(hit)
            todo = [p for p in unfinished if p.run_id not in started]
        except BaseException:
            # interrupted (Ctrl-C, SIGTERM) or failed: stop the runs now instead of waiting
            # for them, so that no worker outlives the sweep
            _stop_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            started_q.close()


def _dask_task(job: _Job, point: RunPoint) -> dict[str, Any]:
    quiet = logging.getLogger("orchestrator")
    if not quiet.handlers and not logging.getLogger().handlers:
        # no logging set up in this worker: keep the FMUs' error logs (tracebacks of failing
        # runs, already in the row) off the worker's stderr instead of Python's last resort
        quiet.addHandler(logging.NullHandler())
    return execute_point(job, point)


#: [s] How long a scheduler address may take to accept a connection (and Dask to connect).
SCHEDULER_TIMEOUT = 5.0


def _require_distributed() -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SweepError("--scheduler needs Dask distributed; in the project's checkout: "
                         "pip install -e '.[dask]'") from None


def check_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Check that a Dask scheduler address accepts a TCP connection within ``timeout`` s.

    ``tcp://host:port``, ``tls://host:port`` or ``host:port`` (default port 8786); other
    protocols (``inproc://``, ``ucx://``, ...) are left to Dask.

    Raises
    ------
    SweepError
        With a one-line message naming the address and why it cannot be reached.
    """
    import socket
    from urllib.parse import urlsplit

    text = address.strip()
    scheme = text.split("://", 1)[0].lower() if "://" in text else "tcp"
    if scheme not in ("tcp", "tls"):
        return
    try:
        parts = urlsplit(text if "://" in text else f"tcp://{text}")
        host, port = parts.hostname, parts.port or 8786
    except ValueError as exc:
        raise SweepError(f"--scheduler {address!r}: not an address of the form tcp://host:port "
                         f"({exc})") from None
    if not host:
        raise SweepError(f"--scheduler {address!r}: not an address of the form tcp://host:port")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise SweepError(f"--scheduler {address}: cannot reach the Dask scheduler at "
                         f"{host}:{port} within {timeout:g} s ({why}); is it running?") from None


def _run_dask(job: _Job, points: list[RunPoint], scheduler: Any, on_row: RowCallback) -> None:
    _require_distributed()
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        if not client.scheduler_info().get("workers"):
            client.wait_for_workers(1, timeout=60)
        shipped = client.scatter(job, broadcast=True, hash=False)
        token = sha256_hex(f"{time.time_ns()}{os.getpid()}".encode())[:8]
        futures = {client.submit(_dask_task, shipped, p, key=f"maglev-run-{p.run_id}-{token}",
                                 pure=False): p for p in points}
        try:
            for fut in as_completed(list(futures)):
                p = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    row = _crash_row(p, f"{type(exc).__name__}: {one_line(str(exc))}")
                on_row(row)
                fut.release()
        finally:
            client.cancel([f for f in futures if not f.done()])
            client.cancel([shipped])
    finally:
        if own:
            client.close()


def run_sweep(sweep: Sweep, out_dir: Path | str, *, workers: int | None = None,
              scheduler: Any = None, retry_failed: bool = False, progress: bool = True,
              log_level: int | None = None,
              on_row: RowCallback | None = None, checks: Sequence[PreRunCheck] = ()) -> SweepResult:
    """Run the points of ``sweep`` not yet in its results table.

    Parameters
    ----------
    sweep : Sweep
    out_dir : Path or str
        The table is ``<out_dir>/<sweep name>/<sweep name>.csv`` (:func:`table_path`).
    workers : int, optional
        Local spawned worker processes (default: the CPUs available; ``0``: in this process).
    scheduler : str, distributed.Client or cluster, optional
        Run on this Dask cluster instead of the local pool.
    retry_failed : bool
        Also re-run the points whose row has a status other than ``ok``.
    progress : bool
        Show progress on stderr: a tqdm bar with ETA on a terminal, progress lines elsewhere
        (:class:`orchestrator.progress.ProgressBar`).
    log_level : int, optional
        Logging level configured in local worker processes (``None``: not configured).
    on_row : callable, optional
        Called with every new row, after it is written.
    checks : sequence of callables
        The master's pre-run checks of every run (:data:`orchestrator.master.PreRunCheck`:
        module-level functions, which reach worker processes by name); their warnings go to
        the log.

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepError
        If the options conflict or Dask is not installed.  Failing runs never raise.
    """
    from ..progress import ProgressBar

    t0 = time.perf_counter()
    if workers is not None and scheduler is not None:
        raise SweepError("give either workers (local pool) or a scheduler (Dask), not both")
    if workers is not None and workers < 0:
        raise SweepError(f"workers = {workers} must be >= 0")
    if scheduler is not None:
        _require_distributed()
        if isinstance(scheduler, str):
            check_scheduler(scheduler)
    table = Table(table_path(out_dir, sweep.name), sweep.columns)
    ids = [p.run_id for p in sweep.points]
    others = len(set(table.rows) - set(ids))
    if others:
        log.warning("sweep %s: %s has %d row(s) of runs not in this sweep (changed grid, base "
                    "scenario or FMUs); they are kept after this sweep's rows", sweep.name,
                    table.path, others)
    done = {rid for rid, r in table.rows.items()
            if r.get("status") == "ok" or (r.get("status") and not retry_failed)}
    todo = [p for p in sweep.points if p.run_id not in done]
    skipped = len(sweep.points) - len(todo)
    if skipped:
        log.info("sweep %s: %d of %d runs already in %s, skipped", sweep.name, skipped,
                 len(sweep.points), table.path)
    n_workers = workers if workers is not None else len(os.sched_getaffinity(0))
    backend = ("dask" if scheduler is not None else
               "in-process" if n_workers == 0 else f"local pool ({n_workers} spawned workers)")
    bar = ProgressBar(len(todo), "run", sweep.name, enabled=progress, tqdm_options={"smoothing": 0.1})
    n_not_ok = 0
    expected_of = {p.run_id: p.expected for p in sweep.points}

    def record(row: dict[str, Any]) -> None:
        nonlocal n_not_ok
        table.add(row)
        status = row.get("status")
        if status != "ok":
            if status in expected_of.get(row["run_id"], ()):
                log.info("run %s (index %s) %s, as the sweep expects: %s", row["run_id"], row["index"],
                         status, row.get("error"))
            else:
                n_not_ok += 1
                log.warning("run %s (index %s) %s: %s", row["run_id"], row["index"], status,
                            row.get("error"))
        bar.set_postfix(**{"not ok": n_not_ok})   # before the update that may print the last line
        bar.update(1)
        if on_row is not None:
            on_row(row)

    try:
        if todo:
            log.info("sweep %s: %d run(s) on %s", sweep.name, len(todo), backend)
            if scheduler is not None:
                _run_dask(_make_job(sweep, True, checks), todo, scheduler, record)
            elif n_workers == 0:
                job = _make_job(sweep, False, checks)
                for p in todo:
                    record(execute_point(job, p))
            else:
                _run_pool(_make_job(sweep, False, checks), todo, n_workers, record, log_level)
    finally:
        bar.close()
        table.compact(ids)
    wall = time.perf_counter() - t0
    rows = [table.rows[r] for r in ids if r in table.rows]
    failed = sum(1 for r in rows if r.get("status") != "ok")
    ran = len(todo)
    from ..status import count_statuses

    expected = count_statuses(r.get("status") for r in rows
                              if r.get("status") != "ok" and r.get("status") in expected_of.get(r["run_id"], ()))
    return SweepResult(sweep=sweep, table=table.path, rows=rows, ran=ran, skipped=skipped,
                       failed=failed, wall_time=wall, runs_per_second=ran / wall if wall > 0 else 0.0,
                       backend=backend, counts=count_statuses(r.get("status") for r in rows),
                       expected=expected)

