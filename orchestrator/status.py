"""Run status: what became of a run, judged from its recorded columns and its ``[metrics]``.

One small set of statuses is used by ``orchestrate run`` (its final line and exit status),
by sweeps (the ``status`` column and the summary counts) and by the paper report:

``ok``
    The run reached its stop time and none of the outcomes below happened, or only ones
    that the scenario declares expected (``[metrics] expect``).
``touchdown``
    The shaft touched the backup bearing: a recorded ``<instance>.touchdown`` column (or
    the column named by ``[metrics.health] touchdown``) is above 0.5 at a time after the
    scenario's start (``t > 0``).
``unstable``
    A recorded column became non-finite (NaN or inf; columns listed in ``[metrics.health]
    allow_nonfinite`` excepted), or a tracking error exceeded the scenario's own limit
    ``[metrics] max_abs_error_m``.
``failed``
    The run did not reach its stop time: an FMI call failed (the FMU logged an error or
    returned discard, error or fatal), the master stopped it, or its metrics could not be
    computed.
``crashed``
    Sweeps only: the run killed its worker process.

Precedence, when several apply: ``failed``, ``touchdown``, ``unstable`` (a touchdown
usually also means large errors; it is the more specific finding).

Warnings, which do not change the status but are reported with it: the controller's
counters ``n_saturated`` (samples at which a coil input was clipped to its limit: normal in
fast transients, a hint of a weak design if it grows) and ``n_missing`` (samples whose
measurement was non-finite and bridged by the observer's prediction), when recorded and
non-zero at the end of the run.

Keys of the scenario's ``[metrics]`` table read here (validated with the other keys by
:func:`orchestrator.metrics.validate_metrics_spec`)::

    [metrics]
    expect = "touchdown"          # or a list: outcomes this scenario intends (touchdown, unstable)
    max_abs_error_m = 5e-5        # [m] limit on abs(signal - reference) of every [[metrics.tracking]]
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .schema import close_matches

__all__ = ["STATUSES", "EXPECTABLE", "RunStatus", "classify_run", "failed_status", "expected_outcomes",
           "validate_status_spec", "count_statuses", "format_counts"]

#: Every status, in report order.
STATUSES: tuple[str, ...] = ("ok", "touchdown", "unstable", "failed", "crashed")
#: Outcomes a scenario may declare expected (``[metrics] expect``).
EXPECTABLE: tuple[str, ...] = ("touchdown", "unstable")


@dataclass(frozen=True)
class RunStatus:
    """The status of one run.

    Attributes
    ----------
    status : str
        The reported status, one of :data:`STATUSES` (``ok`` for an expected outcome).
    outcome : str
        What happened, before the scenario's expectations are applied.
    detail : str
        One line on what happened (empty for a plain ``ok``).
    warnings : tuple[str, ...]
        Counters worth knowing that do not make the run fail (see the module docstring).
    """

    status: str
    outcome: str
    detail: str = ""
    warnings: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """True for status ``ok`` (expected outcomes included)."""
        return self.status == "ok"

    @property
    def expected(self) -> bool:
        """True if the outcome is not ``ok`` but one the scenario declares expected."""
        return self.status == "ok" and self.outcome != "ok"

    def message(self) -> str:
        """One line: ``ok``, ``ok (touchdown at 7.1 ms, expected)``, ``touchdown: at 31 ms ...``."""
        if self.expected:
            text = f"ok ({self.detail}, expected)"
        elif self.ok:
            text = "ok"
        else:
            text = f"{self.status}: {self.detail}" if self.detail else self.status
        if self.warnings:
            text += f"; warnings: {', '.join(self.warnings)}"
        return text


def expected_outcomes(spec: Mapping[str, Any]) -> frozenset[str]:
    """The outcomes ``[metrics] expect`` declares (a string or a list of strings)."""
    raw = spec.get("expect", ())
    if isinstance(raw, str):
        raw = [raw]
    return frozenset(str(x) for x in raw)


def validate_status_spec(spec: Mapping[str, Any]) -> None:
    """Check ``[metrics] expect`` and ``[metrics] max_abs_error_m``.

    Raises
    ------
    ScenarioError
        Naming the bad value (with close matches for a misspelt outcome).
    """

    if "expect" in spec:
        raw = spec["expect"]
        items = [raw] if isinstance(raw, str) else raw
        if not isinstance(items, list) or not all(isinstance(x, str) for x in items):
            raise ScenarioError(f"[metrics] expect must be an outcome or a list of outcomes "
                                f"({', '.join(EXPECTABLE)}), not {raw!r}")
        for x in items:
            if x not in EXPECTABLE:
                raise ScenarioError(f"[metrics] expect: '{x}' is not an outcome a scenario can "
                                    f"expect ({', '.join(EXPECTABLE)}){close_matches(x, EXPECTABLE, n=2)}")
    if "max_abs_error_m" in spec:
        v = spec["max_abs_error_m"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ScenarioError(f"[metrics] max_abs_error_m = {v!r} must be a number > 0 [m]")


def _touchdown_columns(data: Mapping[str, NDArray[Any]], spec: Mapping[str, Any]) -> list[str]:
    health = spec.get("health") or {}
    cols = [c for c in data if c.rpartition(".")[2] == "touchdown"]
    named = health.get("touchdown")
    if isinstance(named, str) and named in data and named not in cols:
        cols.append(named)
    return cols


def _ms(t: float) -> str:
    return f"{t * 1e3:.4g} ms"


def failed_status(detail: str) -> RunStatus:
    """The status of a run that did not reach its stop time (``detail``: the error)."""
    return RunStatus("failed", "failed", " ".join(detail.split()))


def classify_run(data: Mapping[str, NDArray[Any]], spec: Mapping[str, Any] | None = None, *,
                 completed: bool = True, error: str | None = None) -> RunStatus:
    """The status of a run from its recorded columns (see the module docstring).

    Parameters
    ----------
    data : mapping
        ``time`` and the recorded ``instance.variable`` columns.
    spec : mapping, optional
        The scenario's ``[metrics]`` table (``expect``, ``max_abs_error_m``, ``health``,
        ``tracking``).
    completed : bool
        False if the run stopped before its stop time.
    error : str, optional
        Why it stopped (for ``failed``).

    Returns
    -------
    RunStatus
    """
    spec = spec or {}
    if not completed:
        return failed_status(error or "the run stopped before its stop time")
    t = np.asarray(data.get("time", np.zeros(0)), dtype=float)
    warnings: list[str] = []
    for name, what in (("n_saturated", "samples with a clipped coil input"),
                       ("n_missing", "samples with a missing measurement")):
        for col in data:
            if col.rpartition(".")[2] == name and len(data[col]):
                last = float(np.asarray(data[col], dtype=float)[-1])
                if math.isfinite(last) and last > 0:
                    warnings.append(f"{int(last)} {what} ({col})")
    findings: list[tuple[str, str]] = []
    after = t > (t[0] if t.size else 0.0)
    for col in _touchdown_columns(data, spec):
        td = (np.asarray(data[col], dtype=float) > 0.5) & after
        if td.any():
            first = float(t[int(np.argmax(td))])
            contact = float(np.sum(np.diff(t)[td[1:]])) if t.size > 1 else 0.0
            findings.append(("touchdown", f"{col} at {_ms(first)}, {_ms(contact)} in contact"))
            break
    allowed = set((spec.get("health") or {}).get("allow_nonfinite", []))
    bad = [c for c, x in data.items() if c not in allowed
           and not np.all(np.isfinite(np.asarray(x, dtype=float)))]
    if bad:
        first_bad = min(float(t[int(np.argmax(~np.isfinite(np.asarray(data[c], dtype=float))))])
                        for c in bad) if t.size else float("nan")
        findings.append(("unstable", f"non-finite values in {', '.join(bad[:3])}"
                                     f"{' ...' if len(bad) > 3 else ''} from {_ms(first_bad)}"))
    limit = spec.get("max_abs_error_m")
    if limit is not None:
        for tr in spec.get("tracking", []):
            sig, ref = tr.get("signal"), tr.get("reference")
            if sig in data and ref in data:
                e = np.abs(np.asarray(data[sig], dtype=float) - np.asarray(data[ref], dtype=float))
                peak = float(np.nanmax(e)) if e.size and np.isfinite(e).any() else float("nan")
                if not peak <= float(limit):
                    findings.append(("unstable", f"max abs({sig} - {ref}) = {peak * 1e6:.4g} um "
                                                 f"> max_abs_error_m = {float(limit) * 1e6:.4g} um"))
                    break
    if not findings:
        return RunStatus("ok", "ok", "", tuple(warnings))
    order = {s: i for i, s in enumerate(STATUSES)}
    findings.sort(key=lambda f: order[f[0]])    # stable: touchdown before unstable
    expected = expected_outcomes(spec)
    unexpected = [f for f in findings if f[0] not in expected]
    if not unexpected:
        return RunStatus("ok", findings[0][0], "; ".join(d for _, d in findings), tuple(warnings))
    status = unexpected[0][0]
    return RunStatus(status, status, "; ".join(d for _, d in unexpected), tuple(warnings))


def count_statuses(statuses: Iterable[Any]) -> dict[str, int]:
    """``{status: count}``, statuses of :data:`STATUSES` first (in that order), then others."""
    counts: dict[str, int] = {}
    for s in statuses:
        key = str(s) if s else "unknown"
        counts[key] = counts.get(key, 0) + 1
    known = {s: counts[s] for s in STATUSES if s in counts}
    known.update({s: n for s, n in sorted(counts.items()) if s not in known})
    return known


def format_counts(counts: Mapping[str, int]) -> str:
    """``"50 runs: 43 ok, 7 touchdown"`` (``"0 runs"`` for none)."""
    total = sum(counts.values())
    head = f"{total} run{'s' if total != 1 else ''}"
    if not counts:
        return head
    return head + ": " + ", ".join(f"{n} {s}" for s, n in counts.items())
