"""Parameter studies: many runs of one base scenario, on a local process pool or a Dask cluster.

A sweep file (TOML) names a base scenario, the sweep variables (a grid and/or random
samples) and what every run sets, as expressions of the variables::

    [sweep]
    name = "ta-discretization"      # required; names the results table
    description = "..."             # optional
    base = "study-step"             # built-in scenario name, or a .toml path (relative to this file)

    [grid]                          # the product of all axes, in file order
    Ta = [0.25e-3, 0.5e-3, 1e-3]    # a variable: an array of values ...
    s0 = {start = 300.0, stop = 700.0, num = 5}               # ... or linspace (scale = "log": geomspace)
    seed = {range = [0, 20]}        # ... or integers start <= i < stop (optional third: step)
    "controller.discretization" = [0, 1]   # an axis named like a target sets that target

    [random]                        # random samples; with a grid: every grid point x every sample
    samples = 20
    rng_seed = 1                    # numpy default_rng seed: the same samples on every re-run
    [random.m_err]
    distribution = "uniform"        # uniform / loguniform (low, high), normal (mean, std),
    low = -0.3                      # integers (low <= i < high), choice (values = [...])
    high = 0.3

    [set]                           # target = expression of the variables (or a plain value)
    "controller.Ta" = "Ta"
    "scenario.step_size" = "Ta / 5"          # the communication step must stay Ta/N
    "metrics.sample_period" = "Ta"
    "controller.m" = "base * (1 + m_err)"    # base: the target's value in the base scenario
    "controller.k_*" = "base * 0.9"          # a glob: every matching parameter of the instance
    "plant.noise_seed" = "seed"

    [summary]                       # extra per-run columns: [reduction, recorded column]
    touchdown = ["max", "plant.touchdown"]   # max, min, mean, last, max_abs

Targets are ``<instance>.<parameter or input>`` of the base scenario's FMUs (start values),
``scenario.stop_time`` / ``scenario.step_size``, and ``metrics.sample_period`` /
``metrics.phases``.  Expressions are arithmetic (``+ - * / // % **``, comparisons, ``and``,
``or``, ``not``, ``x if c else y``) over the variables, ``base``, ``pi`` and ``e``, with the
functions ``abs min max round int float sqrt exp log log10 ceil floor``; no intermediate
result may be an integer above 1024 bits or a text above 10 000 characters (checked before
``**`` and ``*`` compute it, so ``10 ** 10 ** 10`` fails at once).  Everything is
checked when the file is loaded: unknown keys, variables, instances or parameters are
errors with close matches; a variable that no target uses and a target set twice too; and
the scenario of every point is validated (:func:`~orchestrator.scenario.scenario_from_dict`:
e.g. a ``Ta`` that the step does not divide), so such a mistake stops the sweep before its
first run instead of ending as a failed row.

Each run is identified by a hash of what it sets, the base scenario and the FMU files
(``run_id``).  The results table ``<out>/<name>/<name>.csv`` gets one row per finished run
(``run_id``, ``index``, ``status``, ``error``, times, the variables, the targets' values, the
summary columns and the flattened metrics of the base scenario's ``[metrics]``, e.g.
``tracking_Y.all.max_abs_error_m``), appended and flushed as runs finish; running the sweep
again skips the runs already in the table.  Every row's ``status`` is one of
:data:`orchestrator.status.STATUSES`: ``ok``, ``touchdown``, ``unstable`` (judged from the
recorded columns and the base scenario's ``[metrics]``, which may declare an outcome
expected), ``failed`` (the run raised; the error is in ``error``) or ``crashed`` (it killed
its worker process); a row that is not ok says why in ``error``.  A failing run is a row,
never an exception of the sweep; :meth:`SweepResult.summary` counts the statuses.

Execution
---------
* ``workers = N >= 1``: a local pool of ``N`` *spawned* worker processes, kept for the
  whole sweep.  Never forked: the calling process may have loaded FMUs (``orchestrate
  paper`` has), and PythonFMU's embedded interpreter state must not be inherited; a fork
  did work in a quick test, but spawning costs only about 1 s per worker (imports, first
  FMU load 0.6 s) and is what Dask's nanny does too.  Each worker imports the FMUs' Python
  model once and reuses its interpreter and the FMU files; every run instantiates fresh
  FMU instances through the unchanged :func:`~orchestrator.master.run_scenario`.
  Measured per FMU: extract + load + instantiate + initialize + free 45-52 ms, against
  5 ms for ``fmi2Reset`` + initialize; that is 5-10 % of a 0.4-2 s run, and a fresh
  instance is the only safe choice after a failed run (a PythonFMU instance must not be
  used after ``fmi2Fatal``), so runs use fresh instances.
  The workers get ``OPENBLAS_NUM_THREADS=1`` (and OMP/MKL, unless set): two workers with
  multi-threaded BLAS on two cores made the metrics 5-20 times slower.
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
* Several processes may write one table: :class:`Table` locks and merges.
"""
from __future__ import annotations

import ast
import atexit
import contextlib
import copy
import csv
import fnmatch
import hashlib
import io
import itertools
import json
import logging
import math
import multiprocessing
import os
import re
import shutil
import sys
import tempfile
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeAlias

import numpy as np

from .errors import MasterError, ScenarioError, SweepError
from .scenario import _Ctx as _ScenarioCtx
from .scenario import _close, _one_line, _type_name

__all__ = [
    "SWEEP_DIR", "Sweep", "RunPoint", "SweepResult", "Table", "builtin_sweeps", "sweep_path",
    "load_sweep", "sweep_from_dict", "run_sweep", "execute_point", "read_table", "table_path",
    "flatten_metrics", "FIXED_COLUMNS", "SCHEDULER_TIMEOUT", "check_scheduler",
]

log = logging.getLogger(__name__)

#: Folder of the built-in sweep files.
SWEEP_DIR = Path(__file__).resolve().parent / "sweeps"

#: The first columns of every results table, in order.
FIXED_COLUMNS: tuple[str, ...] = ("run_id", "index", "status", "error", "wall_time_s",
                                  "reached_time_s", "n_steps")

Value: TypeAlias = float | int | bool | str

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]*$")
_SCENARIO_TARGETS = ("stop_time", "step_size")
_METRICS_TARGETS = ("sample_period", "phases")
_REDUCTIONS = ("max", "min", "mean", "last", "max_abs")
_DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                  "normal": ("mean", "std"), "integers": ("low", "high"), "choice": ("values",)}
_FUNCS: dict[str, Callable[..., Any]] = {
    "abs": abs, "min": min, "max": max, "round": round, "int": int, "float": float,
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10,
    "ceil": math.ceil, "floor": math.floor}
_CONSTS: dict[str, Value] = {"pi": math.pi, "e": math.e}
#: Largest integer (in bits) and string (in characters) an expression may produce: a start
#: value needs neither more than a double's range nor long texts; the limits keep a typo like
#: ``10 ** 10 ** 10`` from computing a number of 33 billion bits (it would never finish).
_MAX_INT_BITS = 1024
_MAX_STR_LEN = 10_000


def _bounded(value: Any) -> Any:
    """``value``, if its size is within the limits of an expression's result."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > _MAX_INT_BITS:
        raise OverflowError(f"integer of {value.bit_length()} bits exceeds {_MAX_INT_BITS} bits")
    if isinstance(value, str) and len(value) > _MAX_STR_LEN:
        raise OverflowError(f"text of {len(value)} characters exceeds {_MAX_STR_LEN}")
    return value


def _mul(a: Any, b: Any) -> Any:
    """``a * b``, refusing a repeated text longer than the limit before building it."""
    for text, n in ((a, b), (b, a)):
        if isinstance(text, str) and isinstance(n, int) and len(text) * n > _MAX_STR_LEN:
            raise OverflowError(f"text of {len(text) * n} characters exceeds {_MAX_STR_LEN}")
    return a * b


def _pow(a: Any, b: Any) -> Any:
    """``a ** b``, refusing an integer result above the limit before computing it."""
    if isinstance(a, int) and isinstance(b, int) and abs(a) > 1 and b > 0:
        bits = b * math.log2(abs(a))
        if bits > _MAX_INT_BITS:
            raise OverflowError(f"{a} ** {b} has about {bits:.3g} bits, more than {_MAX_INT_BITS}")
    return a ** b


_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: _mul,
    ast.Div: lambda a, b: a / b, ast.FloorDiv: lambda a, b: a // b, ast.Mod: lambda a, b: a % b,
    ast.Pow: _pow}
_CMPOPS: dict[type, Callable[[Any, Any], bool]] = {
    ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b, ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b}


# ----------------------------------------------------------------------------- helpers
def _py(value: Any) -> Any:
    """numpy scalars to Python scalars (for JSON, CSV and the FMUs)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class _Ctx(_ScenarioCtx):
    """The scenario parser's helpers, raising :class:`SweepError`."""

    def error(self, message: str) -> SweepError:
        return SweepError(f"{self.label}: {message}")

    def keys(self, table: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
        self.check_keys(table, allowed, where)

    def integer(self, table: Mapping[str, Any], key: str, where: str) -> int:
        value = table.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{where} {key} must be an integer, not {_type_name(value)} {value!r}")
        return value


# ----------------------------------------------------------------------------- expressions
class _Expr:
    """A validated arithmetic expression of the sweep variables (no ``eval``)."""

    def __init__(self, text: str, names: Iterable[str], where: str, ctx: _Ctx) -> None:
        self.text = text
        try:
            self.tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ctx.error(f"{where}: invalid expression {text!r}: {exc.msg}") from None
        allowed = set(names) | {"base"} | set(_CONSTS)
        self.names: set[str] = set()
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Call):
                if not isinstance(node.func, ast.Name) or node.func.id not in _FUNCS or node.keywords:
                    fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
                    raise ctx.error(f"{where}: unknown function '{fname}' in {text!r}"
                                    f"{_close(fname, _FUNCS)}; functions: {', '.join(_FUNCS)}")
            elif isinstance(node, ast.Name):
                if node.id in _FUNCS:
                    continue
                if node.id not in allowed:
                    raise ctx.error(f"{where}: unknown name '{node.id}' in {text!r}"
                                    f"{_close(node.id, allowed)}; variables: "
                                    f"{', '.join(sorted(names)) or '(none)'}")
                self.names.add(node.id)
            elif isinstance(node, ast.Constant):
                if not isinstance(node.value, (int, float, str, bool)):
                    raise ctx.error(f"{where}: constant {node.value!r} not allowed in {text!r}")
            elif not isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Compare,
                                       ast.BoolOp, ast.IfExp, ast.Load, ast.operator,
                                       ast.unaryop, ast.cmpop, ast.boolop)):
                raise ctx.error(f"{where}: '{ast.unparse(node)}' is not allowed in an expression "
                                f"({text!r}); use arithmetic, comparisons and the listed functions")
            if isinstance(node, ast.BinOp) and type(node.op) not in _BINOPS:
                raise ctx.error(f"{where}: operator not allowed in {text!r}")
            if isinstance(node, ast.UnaryOp) and not isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
                raise ctx.error(f"{where}: operator not allowed in {text!r}")

    def __call__(self, env: Mapping[str, Any]) -> Any:
        return self._eval(self.tree.body, env)

    def _eval(self, node: ast.AST, env: Mapping[str, Any]) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            return _CONSTS[node.id]
        if isinstance(node, ast.BinOp):
            return _bounded(_BINOPS[type(node.op)](self._eval(node.left, env),
                                                   self._eval(node.right, env)))
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, env)
            return -v if isinstance(node.op, ast.USub) else (+v if isinstance(node.op, ast.UAdd) else not v)
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, env)
            for op, comp in zip(node.ops, node.comparators):
                right = self._eval(comp, env)
                if not _CMPOPS[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.BoolOp):
            vals = (self._eval(v, env) for v in node.values)
            return all(vals) if isinstance(node.op, ast.And) else any(vals)
        if isinstance(node, ast.IfExp):
            return self._eval(node.body if self._eval(node.test, env) else node.orelse, env)
        if isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Name)
            return _bounded(_FUNCS[node.func.id](*(self._eval(a, env) for a in node.args)))
        raise SweepError(f"cannot evaluate {ast.unparse(node)}")  # pragma: no cover - validated


# ----------------------------------------------------------------------------- the sweep
@dataclass(frozen=True)
class _Rule:
    """``[set]`` entry: the concrete targets of a (glob) key and how to compute the value."""

    key: str
    targets: tuple[str, ...]
    expr: _Expr | None
    literal: Value | None
    bases: Mapping[str, Value | None]

    def values(self, env: Mapping[str, Any]) -> dict[str, Value]:
        out: dict[str, Value] = {}
        for target in self.targets:
            if self.expr is None:
                out[target] = self.literal  # type: ignore[assignment]
                continue
            scope = dict(env)
            if "base" in self.expr.names:
                base = self.bases.get(target)
                if base is None:
                    raise SweepError(f"[set] {self.key}: {target} has no value in the base "
                                     "scenario or start value in its FMU, so 'base' is undefined")
                scope["base"] = base
            try:
                value = _py(self.expr(scope))
            except Exception as exc:  # noqa: BLE001 - arithmetic errors of user expressions
                raise SweepError(f"[set] {self.key} = {self.expr.text!r} fails for {target} at "
                                 f"{dict(env)}: {type(exc).__name__}: {exc}") from None
            if isinstance(value, float) and not math.isfinite(value):
                raise SweepError(f"[set] {self.key} = {self.expr.text!r} gives {value!r} for "
                                 f"{target} at {dict(env)}")
            out[target] = value
        return out


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (grid order, then sample order).
    run_id : str
        Hash of the settings, the base scenario and the FMU files (16 hex digits).
    variables : Mapping[str, Value]
        The sweep variables of this run.
    settings : Mapping[str, Value]
        Target -> value (``controller.Ta``, ``scenario.step_size``, ``metrics.sample_period``, ...).
    """

    index: int
    run_id: str
    variables: dict[str, Value]
    settings: dict[str, Value]


@dataclass(frozen=True)
class Sweep:
    """A validated sweep (see the module docstring); build it with :func:`load_sweep`.

    Attributes
    ----------
    name, description : str
    base : Path
        The base scenario file.
    base_raw : Mapping
        Its parsed TOML (not modified).
    variables : tuple[str, ...]
        Sweep variables: grid axes, then random variables, in file order.
    targets : tuple[str, ...]
        Every target set by a run, in ``[set]`` order (axes named like targets first).
    summary : Mapping[str, tuple[str, str]]
        Extra columns: ``name -> (reduction, recorded column)``.
    points : tuple[RunPoint, ...]
        The runs (duplicates removed).
    fmus : Mapping[str, Path]
        Instance -> FMU file of the base scenario.
    source : Path or None
        The sweep file.
    """

    name: str
    description: str
    base: Path
    base_raw: Mapping[str, Any]
    variables: tuple[str, ...]
    targets: tuple[str, ...]
    summary: Mapping[str, tuple[str, str]]
    points: tuple[RunPoint, ...]
    fmus: Mapping[str, Path]
    source: Path | None = None
    fingerprint: str = ""

    @property
    def columns(self) -> list[str]:
        """The leading columns of the results table (metrics columns follow)."""
        cols = list(FIXED_COLUMNS)
        for name in itertools.chain(self.variables, self.targets, self.summary):
            if name not in cols:
                cols.append(name)
        return cols


def builtin_sweeps() -> dict[str, Path]:
    """Built-in sweep files ``{name (file stem): path}``, sorted by name."""
    if not SWEEP_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(SWEEP_DIR.glob("*.toml"))}


def sweep_path(path_or_name: str | Path) -> Path:
    """Resolve a built-in sweep name or a path to a sweep file (raises :class:`SweepError`)."""
    text = str(path_or_name)
    if isinstance(path_or_name, Path) or text.endswith(".toml") or "/" in text or "\\" in text:
        path = Path(path_or_name)
        if not path.is_file():
            raise SweepError(f"sweep file {path} not found")
        return path
    builtins = builtin_sweeps()
    if text not in builtins:
        raise SweepError(f"unknown built-in sweep '{text}'{_close(text, builtins)}; built-in "
                         f"sweeps: {', '.join(builtins) or '(none)'}; give a path ending in .toml "
                         "for a sweep file")
    return builtins[text]


def load_sweep(path_or_name: str | Path, fmu_dir: Path | str | None = None,
               overrides: Mapping[str, Any] | None = None) -> Sweep:
    """Read and validate a sweep file.

    Parameters
    ----------
    path_or_name : str or Path
        A built-in sweep name (a file stem in :data:`SWEEP_DIR`) or a ``.toml`` path.
    fmu_dir : Path or str, optional
        Where the base scenario's FMUs are looked up (as for
        :func:`~orchestrator.scenario.load_scenario`).
    overrides : mapping, optional
        Replace whole top-level tables or keys before validation, e.g.
        ``{"grid": {...}}`` or ``{"sweep.name": "coarse"}`` (used by the built-in studies).

    Returns
    -------
    Sweep

    Raises
    ------
    SweepError
        For any problem of the file, with a one-line message naming the item.
    """
    path = sweep_path(path_or_name)
    try:
        with path.open("rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path.name}: invalid TOML: {_one_line(str(exc))}") from None
    except OSError as exc:
        raise SweepError(f"cannot read sweep file {path}: {exc}") from None
    raw = copy.deepcopy(raw)
    for key, value in (overrides or {}).items():
        table, dot, sub = key.partition(".")
        if dot:
            raw.setdefault(table, {})[sub] = value
        else:
            raw[key] = value
    return sweep_from_dict(raw, base_dir=path.parent, fmu_dir=fmu_dir, label=path.name, source=path)


def _axis_values(ctx: _Ctx, name: str, spec: Any) -> list[Value]:
    where = f"[grid] {name}"
    if isinstance(spec, list):
        if not spec:
            raise ctx.error(f"{where}: empty array")
        for v in spec:
            if not isinstance(v, (int, float, bool, str)):
                raise ctx.error(f"{where}: values must be numbers, booleans or strings, not "
                                f"{_type_name(v)}")
        return list(spec)
    if isinstance(spec, dict):
        if "range" in spec:
            ctx.keys(spec, ("range",), where)
            r = spec["range"]
            if (not isinstance(r, list) or not 2 <= len(r) <= 3
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in r)):
                raise ctx.error(f"{where}: range must be [start, stop] or [start, stop, step] of integers")
            values = list(range(*r))
            if not values:
                raise ctx.error(f"{where}: range {r} is empty")
            return values
        ctx.keys(spec, ("start", "stop", "num", "scale"), where)
        start, stop = ctx.number(spec, "start", where), ctx.number(spec, "stop", where)
        num = ctx.integer(spec, "num", where)
        if num < 1:
            raise ctx.error(f"{where}: num = {num} must be >= 1")
        scale = spec.get("scale", "linear")
        if scale == "linear":
            arr = np.linspace(start, stop, num)
        elif scale == "log":
            if start <= 0 or stop <= 0:
                raise ctx.error(f"{where}: scale = \"log\" needs start, stop > 0")
            arr = np.geomspace(start, stop, num)
        else:
            raise ctx.error(f"{where}: scale must be \"linear\" or \"log\", not {scale!r}")
        return [float(v) for v in arr]
    raise ctx.error(f"{where}: expected an array of values or a table {{start, stop, num}} or "
                    f"{{range = [start, stop]}}, not {_type_name(spec)}")


def _random_samples(ctx: _Ctx, spec: Mapping[str, Any]) -> tuple[list[str], list[dict[str, Value]]]:
    if not spec:
        return [], [{}]
    variables = [k for k, v in spec.items() if isinstance(v, dict)]
    ctx.keys({k: v for k, v in spec.items() if not isinstance(v, dict)}, ("samples", "rng_seed"),
             "[random]")
    if "samples" not in spec:
        raise ctx.error("missing required key 'samples' in [random]")
    n = ctx.integer(spec, "samples", "[random]")
    if n < 1:
        raise ctx.error(f"[random] samples = {n} must be >= 1")
    seed = ctx.integer(spec, "rng_seed", "[random]") if "rng_seed" in spec else 0
    if not variables:
        raise ctx.error("[random] declares no variable ([random.<name>] tables)")
    rng = np.random.default_rng(seed)
    draws: dict[str, list[Value]] = {}
    for name in variables:
        d = spec[name]
        where = f"[random.{name}]"
        dist = d.get("distribution")
        if dist not in _DISTRIBUTIONS:
            raise ctx.error(f"{where} distribution must be one of {', '.join(_DISTRIBUTIONS)}, "
                            f"not {dist!r}{_close(str(dist), _DISTRIBUTIONS)}")
        ctx.keys(d, ("distribution",) + _DISTRIBUTIONS[dist], where)
        if dist == "choice":
            values = d.get("values")
            if not isinstance(values, list) or not values:
                raise ctx.error(f"{where} values must be a non-empty array")
            idx = rng.integers(0, len(values), size=n)
            draws[name] = [values[int(i)] for i in idx]
            continue
        a_key, b_key = _DISTRIBUTIONS[dist]
        a, b = ctx.number(d, a_key, where), ctx.number(d, b_key, where)
        if dist == "uniform":
            if b < a:
                raise ctx.error(f"{where} needs low <= high")
            x = rng.uniform(a, b, size=n)
        elif dist == "loguniform":
            if not 0 < a <= b:
                raise ctx.error(f"{where} needs 0 < low <= high")
            x = np.exp(rng.uniform(math.log(a), math.log(b), size=n))
        elif dist == "normal":
            if b < 0:
                raise ctx.error(f"{where} needs std >= 0")
            x = rng.normal(a, b, size=n)
        else:  # integers
            if not (a.is_integer() and b.is_integer() and a < b):
                raise ctx.error(f"{where} needs integers low < high (high excluded)")
            x = rng.integers(int(a), int(b), size=n)
        draws[name] = [_py(v) for v in x]
    return variables, [{name: draws[name][j] for name in variables} for j in range(n)]


def sweep_from_dict(raw: Mapping[str, Any], *, base_dir: Path | str = ".",
                    fmu_dir: Path | str | None = None, label: str = "sweep",
                    source: Path | None = None) -> Sweep:
    """Validate a sweep given as the dict a sweep TOML file parses to (see :func:`load_sweep`).

    Raises
    ------
    SweepError
    """
    from .scenario import load_scenario, read_interface, scenario_path

    ctx = _Ctx(label)
    raw = copy.deepcopy(dict(raw))
    ctx.keys(raw, ("sweep", "grid", "random", "set", "summary"), "the file (top level)")
    head = ctx.table(raw, "sweep", "[sweep]", required=True)
    ctx.keys(head, ("name", "description", "base"), "[sweep]")
    name = head.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ctx.error("[sweep] name must be a string of letters, digits and _ . + - "
                        "(it names the results table)")
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("[sweep] description must be a string")
    base_ref = head.get("base")
    if not isinstance(base_ref, str):
        raise ctx.error("missing required key 'base' (a scenario name or .toml path) in [sweep]")
    if base_ref.endswith(".toml") and not Path(base_ref).is_absolute():
        base_ref = str(Path(base_dir) / base_ref)
    try:
        base_path = scenario_path(base_ref).resolve()
        base_scenario = load_scenario(base_path, fmu_dir)
    except ScenarioError as exc:
        raise ctx.error(f"[sweep] base: {exc}") from None
    with base_path.open("rb") as f:
        base_raw = tomllib.load(f)
    interfaces = {inst.name: read_interface(inst.fmu) for inst in base_scenario.instances}

    # -- variables
    grid_raw = ctx.table(raw, "grid", "[grid]")
    axes: dict[str, list[Value]] = {}
    for axis, spec in grid_raw.items():
        if not (_IDENT.match(axis) or "." in axis):
            raise ctx.error(f"[grid] {axis}: a variable name must be an identifier (or a target "
                            "instance.parameter)")
        axes[axis] = _axis_values(ctx, axis, spec)
    random_vars, samples = _random_samples(ctx, ctx.table(raw, "random", "[random]"))
    variables = list(axes) + random_vars
    for v in random_vars:
        if v in axes:
            raise ctx.error(f"variable {v} is declared in [grid] and in [random]")
    reserved = set(FIXED_COLUMNS) | {"base"} | set(_CONSTS) | set(_FUNCS)
    for v in variables:
        if v in reserved:
            raise ctx.error(f"variable name '{v}' is reserved ({', '.join(sorted(reserved))})")
        if "." in v and not _IDENT.match(v.partition(".")[0]):
            raise ctx.error(f"variable {v}: not of the form instance.parameter")

    # -- targets
    def settable(inst: str) -> list[str]:
        return [v.name for v in interfaces[inst].variables.values()
                if v.causality in ("parameter", "input", "structuralParameter")
                and v.variability != "constant"]

    def expand(key: str, where: str) -> list[str]:
        target, dot, pname = key.partition(".")
        if not dot or not target or not pname:
            raise ctx.error(f"{where}: target '{key}' must be instance.parameter, "
                            "scenario.<key> or metrics.<key>")
        if target == "scenario":
            if pname not in _SCENARIO_TARGETS:
                raise ctx.error(f"{where}: scenario.{pname} cannot be swept{_close(pname, _SCENARIO_TARGETS)}; "
                                f"scenario targets: {', '.join(_SCENARIO_TARGETS)}")
            return [key]
        if target == "metrics":
            if pname not in _METRICS_TARGETS:
                raise ctx.error(f"{where}: metrics.{pname} cannot be swept{_close(pname, _METRICS_TARGETS)}; "
                                f"metrics targets: {', '.join(_METRICS_TARGETS)}")
            return [key]
        if target not in interfaces:
            raise ctx.error(f"{where}: unknown instance '{target}'{_close(target, interfaces)}; "
                            f"instances of {base_path.name}: {', '.join(interfaces)}")
        names = settable(target)
        if any(c in pname for c in "*?["):
            matched = [n for n in names if fnmatch.fnmatchcase(n, pname)]
            if not matched:
                raise ctx.error(f"{where}: '{key}' matches no parameter or input of {target} "
                                f"({interfaces[target].model_name})")
            return [f"{target}.{n}" for n in matched]
        if pname not in names:
            var = interfaces[target].variables.get(pname)
            why = (f" ({pname} is a {var.causality} {var.variability} variable, not settable)"
                   if var is not None else _close(pname, names))
            raise ctx.error(f"{where}: {target} ({interfaces[target].model_name}) has no "
                            f"parameter or input '{pname}'{why}")
        return [key]

    def base_value(target: str) -> Value | None:
        inst, _, pname = target.partition(".")
        if inst == "scenario":
            return base_raw.get("scenario", {}).get(pname)
        if inst == "metrics":
            return base_raw.get("metrics", {}).get(pname)
        params = base_raw.get("fmus", {}).get(inst, {}).get("parameters", {})
        if pname in params:
            return params[pname]
        return interfaces[inst].variables[pname].start_value()

    rules: list[_Rule] = []
    owner: dict[str, str] = {}

    def add_rule(key: str, targets: list[str], expr: _Expr | None, literal: Value | None,
                 where: str) -> None:
        for t in targets:
            if t in owner:
                raise ctx.error(f"{where}: {t} is already set by {owner[t]}")
            owner[t] = where
        rules.append(_Rule(key, tuple(targets), expr, literal,
                           MappingProxyType({t: base_value(t) for t in targets})))

    for v in variables:
        if "." in v:
            add_rule(v, expand(v, f"[grid] {v}" if v in axes else f"[random.{v}]"),
                     _Expr(f"__v", ["__v"], v, ctx), None, f"variable {v}")
    plain_vars = [v for v in variables if "." not in v]
    for key, value in ctx.table(raw, "set", "[set]").items():
        where = f"[set] {key}"
        targets = expand(key, where)
        if isinstance(value, str):
            add_rule(key, targets, _Expr(value, plain_vars, where, ctx), None, where)
        elif isinstance(value, (int, float, bool, list)):
            add_rule(key, targets, None, value, where)  # type: ignore[arg-type]
        else:
            raise ctx.error(f"{where}: expected an expression string or a value, not {_type_name(value)}")
    used = set().union(*(r.expr.names for r in rules if r.expr is not None)) if rules else set()
    for v in plain_vars:
        if v not in used:
            raise ctx.error(f"variable {v} is not used by any [set] target; use it (e.g. "
                            f"\"instance.parameter\" = \"{v}\") or remove it")
    if not variables:
        raise ctx.error("the sweep has no variable: add a [grid] axis or [random] samples")

    # -- summary columns
    summary: dict[str, tuple[str, str]] = {}
    columns = base_scenario.columns
    for sname, spec in ctx.table(raw, "summary", "[summary]").items():
        where = f"[summary] {sname}"
        if not _IDENT.match(sname) or sname in reserved or sname in variables:
            raise ctx.error(f"{where}: the name must be an identifier other than the variables "
                            "and the fixed columns")
        if not (isinstance(spec, list) and len(spec) == 2 and all(isinstance(s, str) for s in spec)):
            raise ctx.error(f"{where}: expected [reduction, \"instance.variable\"]")
        red, col = spec
        if red not in _REDUCTIONS:
            raise ctx.error(f"{where}: unknown reduction '{red}'{_close(red, _REDUCTIONS)}; "
                            f"reductions: {', '.join(_REDUCTIONS)}")
        if col not in columns:
            raise ctx.error(f"{where}: '{col}' is not recorded by {base_path.name}{_close(col, columns)}")
        summary[sname] = (red, col)

    # -- the runs
    fmus = {inst.name: inst.fmu for inst in base_scenario.instances}
    fingerprint = _sha256(_canonical({
        "base": base_raw, "fmus": {k: _sha256(Path(v).read_bytes()) for k, v in fmus.items()},
        "summary": summary}).encode())
    points: list[RunPoint] = []
    seen: dict[str, int] = {}
    grid_points = itertools.product(*axes.values()) if axes else iter([()])
    for combo in grid_points:
        for sample in samples:
            env: dict[str, Value] = dict(zip(axes, combo))
            env.update(sample)
            settings: dict[str, Value] = {}
            for rule in rules:
                scope = {"__v": env[rule.key]} if rule.key in env else env
                settings.update(rule.values(scope))
            run_id = _sha256(_canonical({"sweep": fingerprint, "settings": settings}).encode())[:16]
            if run_id in seen:
                continue
            seen[run_id] = len(points)
            points.append(RunPoint(len(points), run_id, env, settings))
    n_all = math.prod(len(v) for v in axes.values()) * len(samples)
    if len(points) < n_all:
        log.warning("sweep %s: %d of %d points repeat an earlier point's settings and are run once",
                    name, n_all - len(points), n_all)
    # every point's scenario checked now (about 2 ms each), not found as a failed row after
    # the runs before it
    from .scenario import scenario_from_dict

    for p in points:
        try:
            scenario_from_dict(scenario_dict(base_raw, p.settings), base_dir=base_path.parent,
                               fmu_dir=fmu_dir, label=base_path.name)
        except ScenarioError as exc:
            shown = ", ".join(f"{k} = {v!r}" for k, v in p.variables.items())
            raise ctx.error(f"point {p.index} ({shown}): {exc}") from None
    targets = tuple(owner)
    return Sweep(name=name, description=description, base=base_path,
                 base_raw=MappingProxyType(base_raw), variables=tuple(variables),
                 targets=targets, summary=MappingProxyType(summary), points=tuple(points),
                 fmus=MappingProxyType(fmus), source=source, fingerprint=fingerprint)


# ----------------------------------------------------------------------------- one run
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


def _make_job(sweep: Sweep, ship: bool) -> _Job:
    files: dict[str, _FmuFile] = {}
    for inst, path in sweep.fmus.items():
        data = Path(path).read_bytes()
        files[inst] = _FmuFile(str(path), _sha256(data), data if ship else None)
    return _Job(key=sweep.fingerprint[:16], base_raw=copy.deepcopy(dict(sweep.base_raw)),
                base_dir=str(sweep.base.parent), label=sweep.base.name, fmus=files,
                summary=dict(sweep.summary))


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


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Value | None]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``; lists become JSON strings."""
    out: dict[str, Value | None] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_metrics(value, name + "."))
        elif isinstance(value, (list, tuple)):
            out[name] = json.dumps(value)
        else:
            out[name] = _py(value)
    return out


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


def scenario_dict(base_raw: Mapping[str, Any], settings: Mapping[str, Value]) -> dict[str, Any]:
    """The base scenario's TOML dict with a run's settings applied (a new dict)."""
    raw = copy.deepcopy(dict(base_raw))
    for target, value in settings.items():
        inst, _, pname = target.partition(".")
        if inst == "scenario":
            raw.setdefault("scenario", {})[pname] = value
        elif inst == "metrics":
            raw.setdefault("metrics", {})[pname] = value
        else:
            raw.setdefault("fmus", {}).setdefault(inst, {}).setdefault("parameters", {})[pname] = value
    return raw


def execute_point(job: _Job, point: RunPoint) -> dict[str, Any]:
    """Run one point of a sweep in this process; never raises for a failing run.

    Returns
    -------
    dict
        The table row: fixed columns, variables, settings, summary and flattened metrics.
    """
    from .master import run_scenario
    from .metrics import compute_metrics, validate_metrics_spec
    from .scenario import scenario_from_dict
    from .status import classify_run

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
                result = run_scenario(scenario)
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
        except Exception as exc:  # noqa: BLE001 - a failed run is a row
            row["status"] = "failed"
            row["error"] = f"{type(exc).__name__}: {_one_line(str(exc))}"
            log.debug("run %s failed", point.run_id, exc_info=True)
    row["wall_time_s"] = time.perf_counter() - wall0
    return row


def _nan_to_none(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


# ----------------------------------------------------------------------------- results table
def table_path(out_dir: Path | str, sweep_name: str) -> Path:
    """``<out>/<name>/<name>.csv``."""
    return Path(out_dir) / sweep_name / f"{sweep_name}.csv"


_TEXT_COLUMNS = frozenset({"run_id", "status", "error"})


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse(text: str) -> Value | None:
    if text == "":
        return None
    if text in ("true", "True"):
        return True
    if text in ("false", "False"):
        return False
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path: Path | str) -> list[dict[str, Value | None]]:
    """Rows of a results table, typed (numbers, booleans, ``None`` for empty cells).

    A run that appears more than once (re-run with ``retry_failed``) keeps its last row;
    an incomplete last line (a killed sweep) is dropped.
    """
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None:
        return []
    rows: dict[str, dict[str, Value | None]] = {}
    for cells in reader:
        if len(cells) != len(header):
            continue
        row = {k: (v if k in _TEXT_COLUMNS else _parse(v)) for k, v in zip(header, cells)}
        rid = row.get("run_id")
        if rid and row.get("status"):
            rows[str(rid)] = row
    return list(rows.values())


@contextlib.contextmanager
def _locked(path: Path) -> Any:
    """Hold an exclusive lock on ``<path>.lock`` (``flock`` on POSIX, ``msvcrt.locking`` on
    Windows) for the ``with`` block; the system releases it if the process dies, so a killed
    sweep never leaves a stale lock.  Blocks while another process holds it."""
    lock_path = path.with_name(path.name + ".lock")
    with open(lock_path, "a+b") as f:
        if os.name == "nt":  # pragma: no cover - Windows
            import msvcrt

            while True:
                try:
                    msvcrt.locking(f.fileno(), msvcrt.LK_LOCK, 1)
                    break
                except OSError:
                    continue
            try:
                yield
            finally:
                f.seek(0)
                msvcrt.locking(f.fileno(), msvcrt.LK_UNLCK, 1)
        else:
            import fcntl

            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)


class Table:
    """An append-only CSV results table (one row per finished run, flushed at once).

    The header is the union of the columns seen so far; a row with new columns rewrites
    the file (atomically) with the extended header.  Several processes may write one table
    at once (two sweeps of one name into one folder): every append or rewrite holds the
    lock of :func:`_locked` and first merges the rows the others wrote since (the file
    changed since this process last wrote it), so no process's rows are lost.
    """

    def __init__(self, path: Path, lead: Sequence[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows: dict[str, dict[str, Any]] = {}
        self.header: list[str] = list(lead)
        self._mine: set[str] = set()           # runs recorded by this process
        self._seen: tuple[int, int, int] | None = None   # the file as this process left it
        with _locked(self.path):
            self._merge()
            self._rewrite()

    def _signature(self) -> tuple[int, int, int] | None:
        try:
            st = self.path.stat()
        except FileNotFoundError:
            return None
        return (st.st_ino, st.st_size, st.st_mtime_ns)

    def _merge(self) -> bool:
        """Take in the rows written by others since this process last wrote (under the lock);
        True if the file changed."""
        if self._seen is not None and self._signature() == self._seen:
            return False
        for row in read_table(self.path):
            rid = str(row["run_id"])
            if rid not in self._mine:
                self.rows[rid] = row
                self._extend(row)
        return True

    def _extend(self, row: Mapping[str, Any]) -> bool:
        new = [k for k in row if k not in self.header]
        self.header.extend(new)
        return bool(new)

    def _write_rows(self, f: io.TextIOBase, rows: Iterable[Mapping[str, Any]]) -> None:
        w = csv.writer(f, lineterminator="\n")
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in self.header])

    def _rewrite(self, order: Sequence[str] | None = None) -> None:
        ids = list(order or []) + [r for r in self.rows if r not in set(order or [])]
        tmp = self.path.with_suffix(".csv.part")
        with tmp.open("w", encoding="utf-8", newline="") as f:
            csv.writer(f, lineterminator="\n").writerow(self.header)
            self._write_rows(f, (self.rows[r] for r in ids if r in self.rows))
        os.replace(tmp, self.path)
        self._seen = self._signature()

    def add(self, row: Mapping[str, Any]) -> None:
        """Record a finished run (flushed to disk before returning)."""
        rid = str(row["run_id"])
        with _locked(self.path):
            changed = self._merge()
            self.rows[rid] = dict(row)
            self._mine.add(rid)
            if self._extend(row) or changed:
                self._rewrite()
                return
            with self.path.open("a", encoding="utf-8", newline="") as f:
                self._write_rows(f, [row])
                f.flush()
                os.fsync(f.fileno())
            self._seen = self._signature()

    def compact(self, order: Sequence[str]) -> None:
        """Rewrite with one row per run, the given run ids first, in that order."""
        with _locked(self.path):
            self._merge()
            self._rewrite(order)


# ----------------------------------------------------------------------------- running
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

    def summary(self) -> str:
        """The status counts as one line, e.g. ``"50 runs: 43 ok, 7 touchdown"``."""
        from .status import format_counts

        return format_counts(self.counts)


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
    """Environment inherited by the worker processes spawned inside the ``with`` block."""
    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
    for k in _SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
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
        token = _sha256(f"{time.time_ns()}{os.getpid()}".encode())[:8]
        futures = {client.submit(_dask_task, shipped, p, key=f"maglev-run-{p.run_id}-{token}",
                                 pure=False): p for p in points}
        try:
            for fut in as_completed(list(futures)):
                p = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    row = _crash_row(p, f"{type(exc).__name__}: {_one_line(str(exc))}")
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
              on_row: RowCallback | None = None) -> SweepResult:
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

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepError
        If the options conflict or Dask is not installed.  Failing runs never raise.
    """
    from .progress import ProgressBar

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
    n_failed = 0

    def record(row: dict[str, Any]) -> None:
        nonlocal n_failed
        table.add(row)
        if row.get("status") != "ok":
            n_failed += 1
            log.warning("run %s (index %s) %s: %s", row["run_id"], row["index"], row["status"],
                        row.get("error"))
        bar.update(1)
        bar.set_postfix(failed=n_failed)
        if on_row is not None:
            on_row(row)

    try:
        if todo:
            log.info("sweep %s: %d run(s) on %s", sweep.name, len(todo), backend)
            if scheduler is not None:
                _run_dask(_make_job(sweep, ship=True), todo, scheduler, record)
            elif n_workers == 0:
                job = _make_job(sweep, ship=False)
                for p in todo:
                    record(execute_point(job, p))
            else:
                _run_pool(_make_job(sweep, ship=False), todo, n_workers, record, log_level)
    finally:
        bar.close()
        table.compact(ids)
    wall = time.perf_counter() - t0
    rows = [table.rows[r] for r in ids if r in table.rows]
    failed = sum(1 for r in rows if r.get("status") != "ok")
    ran = len(todo)
    from .status import count_statuses

    return SweepResult(sweep=sweep, table=table.path, rows=rows, ran=ran, skipped=skipped,
                       failed=failed, wall_time=wall, runs_per_second=ran / wall if wall > 0 else 0.0,
                       backend=backend, counts=count_statuses(r.get("status") for r in rows))
