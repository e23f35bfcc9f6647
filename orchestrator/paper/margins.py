"""Stability margins as ISO 14839-3 measures them: the sensitivity function of each bearing axis,
measured through the FMUs (``orchestrate margins SCENARIO``; docs/design.md section 11).

Definition
----------
Per bearing axis ``ax`` in :data:`AXES` an excitation ``e`` is added at the controller's output
(the summing point); the signal before it is ``b`` (the control law's demand) and after it
``a = b + e`` (what goes on to the plant).  The sensitivity function is
``S(f) = A(f)/E(f)``, the ratio of the discrete Fourier transforms of ``a`` and of the injected
signal ``e = a - b`` at the excited frequencies.  ISO 14839-3 (*Mechanical vibration --
Vibration of rotating machinery equipped with active magnetic bearings -- Part 3: Evaluation
of stability margin*) judges the peak ``max |S|`` per axis by the zones of :data:`maglev_control.pid_loop.ISO_ZONES`
(A < 3 = 9.5 dB, B < 4 = 12 dB, C < 5 = 14 dB, D above).

Injection point (:func:`injection_for`)
---------------------------------------
* Controller FMUs with the inputs ``exc_<ax>`` [N] and outputs ``F_ctl_<ax>``, ``F_cmd_<ax>``
  (the project's three controllers; a foreign controller may declare them too): the master
  writes ``e`` into ``exc_<ax>`` at every communication point; ``b = F_ctl_<ax>``,
  ``a = F_cmd_<ax>`` (the axis' force demand after the law and before the allocation (8), so
  that for the flatness controllers the injected loop is linear by (8)).
* Any other controller: the master adds ``+e`` to the connection into the plant input
  ``i_<ax>_p`` (or ``u_<ax>_p``) and ``-e`` to ``i_<ax>_n`` (``u_<ax>_n``), a differential
  current (voltage) as a bias-current amplifier sees it; ``b``/``a`` are the differential
  halves ``(p - n)/2`` of the controller's outputs and of the plant's inputs.  At a pair with
  zero bias (the flatness controller's unloaded axes at hover) this is ill-posed: the force
  ``k i^2/gap^2`` has no first-order response to a current about zero.

Excitation (:func:`design_multisine`)
-------------------------------------
A random-phase odd multisine: lines at the odd multiples ``k f_b`` (``f_b = 1/(N Ta)``, 1 Hz
by default) from ``f_min`` to below the Nyquist frequency ``1/(2 Ta)``, every fourth odd line
left out, equal amplitudes, phases drawn at random (the lowest crest factor of a few seeds),
scaled to a given peak.  One axis at a time, the axes of one speed one after the other in one
run: after a settling time the response is periodic and the DFT over whole periods is
leak-free, so ``S`` follows from one period without windowing (a sine sweep would need one
settled record per frequency: about 180 times as long for the same lines).  The even lines
and the left-out odd lines carry no excitation: what appears there is nonlinear distortion
(even and odd, e.g. the allocation (8) at zero force) or unsettled transients, reported as
``distortion_dB`` (its level relative to the excited lines).  With distortion ``S`` is the best
linear approximation at that amplitude; a second amplitude checks linearity.

API
---
``measure_margins(scenario, fmu_dir=None, *, speeds=(0.0, 500.0, 3000.0), axes=AXES,
amplitudes=(2.0, 1.0), settle=0.2, periods=1, f_min=10.0, f_base=1.0, seed=0,
overrides=None, progress_for=None) -> MarginsResult`` measures; :func:`write_margins` writes the
CSV, JSON, Markdown table and Bode plot; :func:`sensitivity_peak` and :func:`maglev_control.pid_loop.iso_zone` classify.
:func:`closed_loop_response` computes the frequency response of a sampled loop (continuous
plant, discrete controller, delay) for the closed-form checks.
"""
from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maglev_control.pid_loop import ISO_ZONES, iso_zone, sampled_shaft

from ..master import Master, ProgressCallback
from ..scenario import Scenario, VariableRef, load_scenario

__all__ = ["AXES", "AxisSensitivity", "Injection", "MarginsResult", "Multisine", "closed_loop_response",
           "design_multisine", "injection_for", "margins_table", "markdown_table", "measure_margins",
           "plot_sensitivity", "run_margins", "sensitivity_peak", "write_margins"]

log = logging.getLogger(__name__)

#: bearing axes, in the order of the tables
AXES: tuple[str, ...] = ("vy", "vz", "hy", "hz", "x")
#: the spin speeds [rad/s] measured by default
SPEEDS: tuple[float, ...] = (0.0, 500.0, 3000.0)

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def sensitivity_peak(f: ArrayLike, S: ArrayLike) -> tuple[float, float]:
    """``(max |S|, frequency of the maximum [Hz])`` over the measured lines."""
    mag = np.abs(np.asarray(S))
    i = int(np.argmax(mag))
    return float(mag[i]), float(np.asarray(f, dtype=float)[i])


# ----------------------------------------------------------------------------- excitation
@dataclass(frozen=True)
class Multisine:
    """A periodic multisine on the sample grid ``t_k = k Ta``.

    Attributes
    ----------
    Ta : float
        Sampling period [s].
    n_period : int
        Samples per period ``N`` (base frequency ``f_b = 1/(N Ta)``).
    lines : ndarray of int
        Excited harmonics ``k`` (frequencies ``k f_b``).
    phases : ndarray
        Phase of each line [rad].
    scale : float
        Amplitude of each line for a unit peak of the signal.
    """

    Ta: float
    n_period: int
    lines: NDArray[np.int64]
    phases: FloatArray
    scale: float

    @property
    def frequencies(self) -> FloatArray:
        """Excited frequencies [Hz]."""
        return self.lines / (self.n_period * self.Ta)

    def signal(self, n: int, peak: float) -> FloatArray:
        """``n`` samples (from ``k = 0``) of the multisine scaled to the peak ``peak``."""
        k = np.arange(n)
        out = np.zeros(n)
        w = 2.0 * np.pi * self.lines / self.n_period
        for wi, ph in zip(w, self.phases, strict=True):
            out += np.cos(wi * k + ph)
        return out * (peak * self.scale)


def design_multisine(Ta: float, f_min: float = 10.0, f_base: float = 1.0, f_max: float | None = None,
                     seed: int = 0, tries: int = 16, group: int = 4) -> Multisine:
    """Random-phase odd multisine from ``f_min`` to below Nyquist (module docstring).

    Parameters
    ----------
    Ta : float
        Sampling period [s].
    f_min : float
        Lowest excited frequency [Hz].
    f_base : float
        Base frequency [Hz]: ``N = round(1/(f_base Ta))`` samples per period; the excited lines
        are its odd multiples (spacing ``2 f_base``).
    f_max : float, optional
        Highest excited frequency [Hz] (default: the last odd line below ``1/(2 Ta)``).
    seed, tries : int
        The phases of ``tries`` seeds from ``seed`` on are drawn; the lowest crest factor is kept.
    group : int
        Of every ``group`` consecutive odd lines the third is left out (``0``: none): a
        detection line for odd nonlinearities (those of a sign-symmetric allocation, such as
        (8) at zero force, put their distortion on odd lines only); the even lines detect the
        even ones.
    """
    N = int(round(1.0 / (f_base * Ta)))
    if N < 8:
        raise ValueError(f"f_base = {f_base} Hz at Ta = {Ta} s gives {N} samples per period (need >= 8)")
    fb = 1.0 / (N * Ta)
    top = N // 2 - 1 if f_max is None else min(int(math.floor(f_max / fb)), N // 2 - 1)
    odd = [k for k in range(max(1, int(math.ceil(f_min / fb))), top + 1) if k % 2 == 1]
    lines = np.array([k for i, k in enumerate(odd) if group < 3 or i % group != 2], dtype=np.int64)
    if len(lines) == 0:
        raise ValueError(f"no odd multiple of {fb:g} Hz between {f_min:g} Hz and Nyquist {0.5 / Ta:g} Hz")
    best: Multisine | None = None
    for s in range(seed, seed + max(1, tries)):
        phases = np.random.default_rng(s).uniform(0.0, 2.0 * np.pi, len(lines))
        peak = float(np.max(np.abs(Multisine(Ta, N, lines, phases, 1.0).signal(N, 1.0))))
        if best is None or 1.0 / peak > best.scale:
            best = Multisine(Ta, N, lines, phases, 1.0 / peak)
    assert best is not None
    return best


# ----------------------------------------------------------------------------- injection point
@dataclass(frozen=True)
class Injection:
    """Where the excitation of one axis enters and which signals measure it.

    Attributes
    ----------
    axis : str
    kind : str
        ``"fmu"`` (the controller's ``exc_<ax>`` input) or ``"master"`` (added by the master to
        the coil connections into the plant).
    unit : str
        Unit of the injected signal (``N``, or ``A``/``V`` on coil connections).
    signals : Mapping[str, float]
        ``{"instance.input": factor}``: the master writes ``factor * e`` there.
    before, after : tuple of (str, float)
        ``b = sum factor * column`` and ``a`` likewise, over recorded columns.
    """

    axis: str
    kind: str
    unit: str
    signals: Mapping[str, float]
    before: tuple[tuple[str, float], ...]
    after: tuple[tuple[str, float], ...]

    @property
    def columns(self) -> list[str]:
        """The columns to record."""
        return list(dict.fromkeys(c for c, _ in self.before + self.after))


def _combine(data: Mapping[str, FloatArray], terms: Sequence[tuple[str, float]]) -> FloatArray:
    return np.sum([f * np.asarray(data[c], dtype=float) for c, f in terms], axis=0)


def injection_for(scenario: Scenario, axis: str, interfaces: Mapping[str, Any]) -> Injection:
    """The injection point of ``axis`` in ``scenario`` (module docstring): the excitation input of
    the instance that has ``exc_<axis>``, ``F_ctl_<axis>`` and ``F_cmd_<axis>``, else the
    connections into the plant's coil inputs of the pair.

    Raises
    ------
    ValueError
        If neither exists.
    """
    for inst in scenario.instances:
        names = interfaces[inst.name].variables
        if all(n in names for n in (f"exc_{axis}", f"F_ctl_{axis}", f"F_cmd_{axis}")):
            return Injection(axis, "fmu", "N", {f"{inst.name}.exc_{axis}": 1.0},
                             ((f"{inst.name}.F_ctl_{axis}", 1.0),), ((f"{inst.name}.F_cmd_{axis}", 1.0),))
    for sym, unit in (("i", "A"), ("u", "V")):
        conn = {c.target.name: c for c in scenario.connections}
        p, n = conn.get(f"{sym}_{axis}_p"), conn.get(f"{sym}_{axis}_n")
        if p is not None and n is not None and p.target.instance == n.target.instance:
            return Injection(axis, "master", unit, {str(p.target): 1.0, str(n.target): -1.0},
                             ((str(p.source), 0.5), (str(n.source), -0.5)),
                             ((str(p.target), 0.5), (str(n.target), -0.5)))
    raise ValueError(f"scenario {scenario.name}: no injection point for bearing axis {axis}: no instance has "
                     f"the inputs exc_{axis} with outputs F_ctl_{axis}, F_cmd_{axis}, and no connection feeds "
                     f"i_{axis}_p/i_{axis}_n or u_{axis}_p/u_{axis}_n (docs/design.md section 11)")


# ----------------------------------------------------------------------------- results
@dataclass
class AxisSensitivity:
    """The measured sensitivity of one axis at one speed and amplitude."""

    axis: str
    omega: float                  #: spin speed [rad/s]
    amplitude: float              #: peak of the excitation (unit of the injection)
    injection: str                #: "fmu" or "master"
    unit: str                     #: unit of the injected signal
    f: FloatArray                 #: excited frequencies [Hz]
    S: ComplexArray               #: S(f) = after/injected
    distortion_dB: float          #: level at the unexcited lines relative to the excited ones
    wall_time: float = 0.0        #: seconds of the run per axis

    @property
    def peak(self) -> float:
        """``max |S|``."""
        return sensitivity_peak(self.f, self.S)[0]

    @property
    def f_peak(self) -> float:
        """Frequency [Hz] of ``max |S|``."""
        return sensitivity_peak(self.f, self.S)[1]

    @property
    def zone(self) -> str:
        """ISO 14839-3 zone of the peak."""
        return iso_zone(self.peak)


@dataclass
class MarginsResult:
    """All measurements of one ``orchestrate margins`` call.

    ``entries`` holds every (speed, axis, amplitude); :meth:`main` those at the first (reported)
    amplitude; :meth:`linearity` the largest relative difference of ``S`` between amplitudes.
    """

    scenario: str
    controller: str                       #: model name of the controller FMU
    Ta: float
    entries: list[AxisSensitivity] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    def main(self) -> list[AxisSensitivity]:
        """The entries at the first amplitude, by speed then axis."""
        a0 = self.entries[0].amplitude if self.entries else 0.0
        return [e for e in self.entries if e.amplitude == a0]

    def get(self, axis: str, omega: float, amplitude: float | None = None) -> AxisSensitivity:
        """The entry of ``axis`` at ``omega`` (and ``amplitude``, default the first)."""
        a = self.entries[0].amplitude if amplitude is None else amplitude
        for e in self.entries:
            if e.axis == axis and e.omega == omega and e.amplitude == a:
                return e
        raise KeyError((axis, omega, a))

    def linearity(self) -> dict[tuple[float, str], float]:
        """``{(omega, axis): max_f |S_a - S_a0| / |S_a0|}`` over the other amplitudes."""
        out: dict[tuple[float, str], float] = {}
        for e in self.main():
            others = [o for o in self.entries if o.axis == e.axis and o.omega == e.omega and o is not e
                      and o.amplitude != e.amplitude]
            if others:
                out[(e.omega, e.axis)] = max(float(np.max(np.abs(o.S - e.S) / np.abs(e.S))) for o in others)
        return out


# ----------------------------------------------------------------------------- measurement
_HOVER_ZERO = ("X_0", "Y_0", "Z_0", "psi_0", "theta_0")


def _interfaces(scenario: Scenario) -> dict[str, Any]:
    from ..fmu_interface import read_interface
    from ..mapping import mapped_interface

    return {inst.name: mapped_interface(read_interface(inst.fmu), inst.mapping) for inst in scenario.instances}


def _hover_overrides(scenario: Scenario, interfaces: Mapping[str, Any], omega: float) -> dict[str, str | float]:
    """Hover at the centre at the spin speed ``omega``: the controllers' ``trajectory`` (our
    JSON: only the spin), the plants' ``omega_0`` and initial offsets, where they have them."""
    out: dict[str, str | float] = {}
    for inst in scenario.instances:
        names = interfaces[inst.name].variables
        if "trajectory" in names:
            out[f"{inst.name}.trajectory"] = json.dumps({"spin": {"omega0": float(omega)}})
        if "omega_0" in names:
            out[f"{inst.name}.omega_0"] = float(omega)
        for q in _HOVER_ZERO:
            if q in names:
                out[f"{inst.name}.{q}"] = 0.0
    return out


def _sampling_period(scenario: Scenario, interfaces: Mapping[str, Any], instance: str) -> float:
    """The controller's ``Ta`` (its parameter in the scenario, else its start value), else the
    scenario's communication step."""
    spec = scenario.instance(instance)
    if "Ta" in spec.parameters:
        return float(spec.parameters["Ta"])        # type: ignore[arg-type]
    var = interfaces[instance].variables.get("Ta")
    if var is not None and var.start is not None:
        return float(var.start)
    return float(scenario.step_size)


def _controller_instance(inj: Injection) -> str:
    terms = inj.before
    return terms[0][0].split(".", 1)[0]


def _estimate(before: FloatArray, after: FloatArray, ms: Multisine, periods: int) -> tuple[ComplexArray, float]:
    """``S`` at the excited lines from whole periods of ``b`` and ``a`` (module docstring), and
    the distortion level [dB] at the unexcited lines between them."""
    e = after - before
    E, A = np.fft.rfft(e), np.fft.rfft(after)
    bins = ms.lines * periods
    S = A[bins] / E[bins]
    mask = np.zeros(len(A), dtype=bool)
    mask[bins[0]:bins[-1] + 1] = True
    mask[bins] = False
    level = math.sqrt(float(np.mean(np.abs(E[bins]) ** 2)))
    rest = math.sqrt(float(np.mean(np.abs(A[mask]) ** 2))) if mask.any() else 0.0
    distortion = 20.0 * math.log10(max(rest, 1e-300) / level) if level > 0.0 else math.inf
    return S.astype(np.complex128), distortion


def measure_margins(scenario: str | Path, fmu_dir: Path | str | None = None, *,
                    speeds: Sequence[float] = SPEEDS, axes: Sequence[str] = AXES,
                    amplitudes: Sequence[float] = (2.0, 1.0), settle: float = 0.2, periods: int = 1,
                    f_min: float = 10.0, f_base: float = 1.0, seed: int = 0,
                    overrides: Mapping[str, str | float] | None = None,
                    progress_for: Callable[[str], ProgressCallback | None] | None = None) -> MarginsResult:
    """Measure the sensitivity function of each bearing axis through the FMUs of ``scenario``.

    The scenario's FMUs, connections and parameters are used; its trajectory, initial offsets
    and events are replaced by hover at the centre at each speed (:func:`_hover_overrides`),
    its communication step by the controller's ``Ta`` and its records by the signals of the
    injection (:func:`injection_for`).  Per speed and amplitude one run: ``settle`` seconds
    to lift off, then per axis ``settle`` seconds with the axis' multisine on and ``periods``
    whole periods recorded (module docstring).

    Parameters
    ----------
    scenario : str or Path
        Built-in scenario name or ``.toml`` file naming the plant and controller FMUs.
    fmu_dir : Path or str, optional
        Where the scenario's FMUs are looked up.
    speeds : sequence of float
        Spin speeds [rad/s] (plant ``omega_0`` and the controller's spin reference).
    axes : sequence of str
        Bearing axes of :data:`AXES`.
    amplitudes : sequence of float
        Peaks of the excitation (N for the FMU injection, A or V on coil connections); the
        first is the one reported, the others check linearity (:meth:`MarginsResult.linearity`).
    settle : float
        Settling time [s] before the first axis and before each record.
    periods : int
        Whole periods of the multisine per record.
    f_min, f_base : float
        Lowest excited frequency and base frequency [Hz] (:func:`design_multisine`).
    seed : int
        Seed of the random phases.
    overrides : mapping, optional
        ``--set`` style start values applied first (e.g. ``{"controller.s0": 600}``).
    progress_for : callable, optional
        ``progress_for(label)`` returns the progress callback of one run (or ``None``).

    Returns
    -------
    MarginsResult

    Raises
    ------
    ScenarioError, MasterError, ValueError
        Bad scenario, failed run, no injection point.
    """
    for ax in axes:
        if ax not in AXES:
            raise ValueError(f"unknown bearing axis {ax!r}; expected some of {', '.join(AXES)}")
    if not amplitudes or any(not (math.isfinite(a) and a > 0.0) for a in amplitudes):
        raise ValueError(f"amplitudes {list(amplitudes)!r} must be finite and > 0")
    if periods < 1 or not settle >= 0.0:
        raise ValueError(f"periods = {periods} must be >= 1 and settle = {settle} s >= 0")
    user = dict(overrides or {})
    base = load_scenario(scenario, fmu_dir, user)
    interfaces = _interfaces(base)
    injections = [injection_for(base, ax, interfaces) for ax in axes]
    controller = _controller_instance(injections[0])
    Ta = _sampling_period(base, interfaces, controller)
    ms = design_multisine(Ta, f_min=f_min, f_base=f_base, seed=seed)
    N = ms.n_period
    n_s = int(round(settle / Ta))
    seg = n_s + periods * N
    K = n_s + len(axes) * seg
    result = MarginsResult(base.name, base.instance(controller).fmu.stem, Ta,
                           settings={"speeds": [float(w) for w in speeds], "axes": list(axes),
                                     "amplitudes": [float(a) for a in amplitudes], "settle_s": settle,
                                     "periods": periods, "f_min_Hz": f_min, "f_base_Hz": 1.0 / (N * Ta),
                                     "lines": len(ms.lines), "seed": seed, "injection": injections[0].kind,
                                     "unit": injections[0].unit, "overrides": {k: str(v) for k, v in user.items()}})
    columns = list(dict.fromkeys(c for inj in injections for c in inj.columns))
    for omega in speeds:
        for amp in amplitudes:
            sets = {**user, **_hover_overrides(base, interfaces, omega),
                    "scenario.step_size": Ta, "scenario.stop_time": K * Ta}
            sc = load_scenario(scenario, fmu_dir, sets)
            sc = replace(sc, events=(), record=tuple(VariableRef.parse(c) for c in columns))
            signals: dict[str, FloatArray] = {}
            for i, inj in enumerate(injections):
                k0 = n_s + i * seg
                e = np.zeros(K + 1)
                e[k0:k0 + seg] = ms.signal(seg, amp)
                for key, factor in inj.signals.items():
                    signals[key] = signals.get(key, np.zeros(K + 1)) + factor * e
            label = f"margins {base.name} omega={omega:g} amplitude={amp:g}"
            progress = progress_for(label) if progress_for is not None else None
            t0 = time.perf_counter()
            run = Master(sc, progress=progress, signals=signals).run()
            wall = time.perf_counter() - t0
            log.info("%s: %d axes in %.2f s (%.2f s per axis)", label, len(axes), wall, wall / len(axes))
            for i, inj in enumerate(injections):
                shift = 1 if inj.kind == "fmu" else 0      # the FMU shows exc(t_k) with U_{k+1}
                lo = n_s + i * seg + n_s + shift
                window = slice(lo, lo + periods * N)
                b = _combine(run.data, inj.before)[window]
                a = _combine(run.data, inj.after)[window]
                S, dist = _estimate(b, a, ms, periods)
                result.entries.append(AxisSensitivity(inj.axis, float(omega), float(amp), inj.kind, inj.unit,
                                                      ms.frequencies, S, dist, wall / len(axes)))
    return result


# ----------------------------------------------------------------------------- closed forms
def closed_loop_response(plant: tuple[ArrayLike, ArrayLike, ArrayLike],
                         controller: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
                         Ta: float, f: ArrayLike, *, n_y: int, n_u: int, delay: int = 1) -> ComplexArray:
    """Frequency response of a sampled loop: continuous plant, discrete linear controller, delay.

    The plant ``x' = A x + B u``, ``y = C x`` (``plant = (A, B, C)``, no feed-through) is held
    by a zero-order hold (:func:`maglev_control.pid_loop.sampled_shaft`) and sampled at ``t_k = k Ta``.  The controller
    ``xc_{k+1} = Ac xc_k + Bc (y_k, w_k)``, ``(v_k, z_k) = Cc xc_k + Dc (y_k, w_k)``
    (``controller = (Ac, Bc, Cc, Dc)``; the first ``n_y`` inputs are the plant's outputs, the
    rest external inputs ``w``; the first ``n_u`` outputs drive the plant, the rest ``z`` are
    measured) acts with ``delay`` sampling periods of computation delay: ``u_k = v_{k - delay}``
    (``delay = 1``: the value computed at ``t_k`` is held on ``[t_{k+1}, t_{k+2})``, the timing
    of docs/design.md section 7).

    Returns
    -------
    ndarray, shape (len(f), n_z, n_w)
        ``H(f)`` from ``w`` to ``z`` at ``z = exp(j 2 pi f Ta)``.

    Examples
    --------
    A PID ``v = K(z) y + w`` measured as ``z = (K y, K y + w)`` gives the sensitivity
    ``S = H[:, 1, 0] / (H[:, 1, 0] - H[:, 0, 0])`` (after over injected), whatever ``K``.
    """
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in plant)
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(M, dtype=float)) for M in controller)
    n, nc = A.shape[0], Ac.shape[0]
    B, C = B.reshape(n, -1), C.reshape(-1, n)
    if B.shape[1] != n_u or C.shape[0] != n_y:
        raise ValueError(f"plant has {B.shape[1]} inputs and {C.shape[0]} outputs, expected {n_u} and {n_y}")
    Bc, Cc, Dc = Bc.reshape(nc, -1), Cc.reshape(-1, nc), Dc.reshape(Cc.shape[0], Bc.shape[1])
    n_w, n_z = Bc.shape[1] - n_y, Cc.shape[0] - n_u
    if n_w < 1 or n_z < 1 or delay < 0:
        raise ValueError("the controller needs external inputs and measured outputs beyond the loop's; delay >= 0")
    Ad, Bd = sampled_shaft(A, B, Ta)
    Bcy, Bcw = Bc[:, :n_y], Bc[:, n_y:]
    Cv, Cz = Cc[:n_u], Cc[n_u:]
    Dvy, Dvw, Dzy, Dzw = Dc[:n_u, :n_y], Dc[:n_u, n_y:], Dc[n_u:, :n_y], Dc[n_u:, n_y:]
    nd = delay * n_u
    N = n + nc + nd
    Acl = np.zeros((N, N))
    Bcl = np.zeros((N, n_w))
    # v_k = Cv xc + Dvy C x + Dvw w
    V_x, V_c, V_w = Dvy @ C, Cv, Dvw
    ix, ic = slice(0, n), slice(n, n + nc)
    Acl[ix, ix] = Ad
    if delay == 0:
        Acl[ix, ix] += Bd @ V_x
        Acl[ix, ic] = Bd @ V_c
        Bcl[ix] = Bd @ V_w
    else:
        Acl[ix, n + nc + (delay - 1) * n_u:N] = Bd              # u_k = the oldest entry of the line
        Acl[n + nc:n + nc + n_u, ix] = V_x                       # the newest entry: v_k
        Acl[n + nc:n + nc + n_u, ic] = V_c
        Bcl[n + nc:n + nc + n_u] = V_w
        for j in range(1, delay):
            Acl[n + nc + j * n_u:n + nc + (j + 1) * n_u, n + nc + (j - 1) * n_u:n + nc + j * n_u] = np.eye(n_u)
    Acl[ic, ix] = Bcy @ C
    Acl[ic, ic] = Ac
    Bcl[ic] = Bcw
    Ccl = np.zeros((n_z, N))
    Ccl[:, ix] = Dzy @ C
    Ccl[:, ic] = Cz
    out = np.empty((len(np.atleast_1d(f)), n_z, n_w), dtype=np.complex128)
    I = np.eye(N)
    for i, fi in enumerate(np.atleast_1d(np.asarray(f, dtype=float))):
        z = np.exp(2j * np.pi * fi * Ta)
        out[i] = Ccl @ np.linalg.solve(z * I - Acl, Bcl) + Dzw
    return out


# ----------------------------------------------------------------------------- output
def _db(x: float) -> float:
    return 20.0 * math.log10(x) if x > 0.0 else -math.inf


def margins_table(result: MarginsResult) -> list[dict[str, Any]]:
    """One row per speed and axis at the reported amplitude: peak, its frequency, zone, distortion,
    linearity (largest relative difference to the other amplitudes) and the time per axis."""
    lin = result.linearity()
    rows = []
    for e in result.main():
        rows.append({"omega_rad_s": e.omega, "axis": e.axis, "max_S": e.peak, "max_S_dB": _db(e.peak),
                     "f_peak_Hz": e.f_peak, "zone": e.zone, "distortion_dB": e.distortion_dB,
                     "linearity": lin.get((e.omega, e.axis), float("nan")), "seconds_per_axis": e.wall_time})
    return rows


def markdown_table(result: MarginsResult) -> str:
    """The peak table of :func:`margins_table` as Markdown."""
    head = ("| omega [rad/s] | axis | max abs(S) | [dB] | at [Hz] | zone | distortion [dB] | "
            "amplitudes differ by | s per axis |\n|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in margins_table(result):
        lin = "" if not math.isfinite(r["linearity"]) else f"{100 * r['linearity']:.2g} %"
        lines.append(f"| {r['omega_rad_s']:g} | {r['axis']} | {r['max_S']:.2f} | {r['max_S_dB']:.1f} | "
                     f"{r['f_peak_Hz']:.0f} | {r['zone']} | {r['distortion_dB']:.0f} | {lin} | "
                     f"{r['seconds_per_axis']:.1f} |")
    return "\n".join(lines)


def plot_sensitivity(result: MarginsResult, path: Path, title: str = "") -> Path:
    """Bode magnitude of ``S`` per axis [dB] over frequency [Hz] (log axis), one panel per speed,
    with the ISO 14839-3 zone limits drawn."""
    from ..plots import pyplot

    plt = pyplot()
    speeds = list(dict.fromkeys(e.omega for e in result.main()))
    fig, axs = plt.subplots(len(speeds), 1, figsize=(8, 2.8 * len(speeds) + 0.6), sharex=True, squeeze=False)
    colors = dict(zip(AXES, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"), strict=True))
    for ax, omega in zip(axs[:, 0], speeds, strict=True):
        for e in (e for e in result.main() if e.omega == omega):
            ax.semilogx(e.f, 20.0 * np.log10(np.abs(e.S)), color=colors.get(e.axis), lw=1.2,
                        label=f"{e.axis}: max {e.peak:.2f} ({_db(e.peak):.1f} dB) at {e.f_peak:.0f} Hz, zone {e.zone}")
        for (name, limit), ls in zip(ISO_ZONES, ("--", "-.", ":"), strict=True):
            ax.axhline(_db(limit), color="0.3", lw=0.9, ls=ls,
                       label=f"ISO 14839-3 zone {name}/{chr(ord(name) + 1)}: |S| = {limit:g} ({_db(limit):.1f} dB)")
        top = max([_db(limit) for _, limit in ISO_ZONES] + [_db(e.peak) for e in result.main() if e.omega == omega])
        ax.set_ylim(top=top + 3.0)
        ax.set_ylabel("|S| in dB")
        ax.set_title(f"omega = {omega:g} rad/s", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6.5, loc="lower right", ncol=2)
    axs[-1, 0].set_xlabel("f in Hz")
    fig.suptitle(title or f"sensitivity S = after/injected, {result.controller} ({result.scenario}), "
                 f"Ta = {result.Ta * 1e3:g} ms", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_margins(result: MarginsResult, folder: Path | str) -> dict[str, Path]:
    """Write ``sensitivity.csv`` (``S(f)`` per speed, axis and amplitude: magnitude, dB, phase),
    ``margins.json`` (settings and the peak table), ``margins.md`` and ``sensitivity.png`` into
    ``folder`` (created); returns their paths by kind."""
    import csv

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"csv": folder / "sensitivity.csv", "json": folder / "margins.json", "md": folder / "margins.md",
             "png": folder / "sensitivity.png"}
    with paths["csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["omega_rad_s", "axis", "amplitude", "f_Hz", "abs_S", "abs_S_dB", "phase_deg", "re_S", "im_S"])
        for e in result.entries:
            for fi, Si in zip(e.f, e.S, strict=True):
                w.writerow([repr(e.omega), e.axis, repr(e.amplitude), repr(float(fi)), repr(float(abs(Si))),
                            repr(_db(float(abs(Si)))), repr(float(np.degrees(np.angle(Si)))),
                            repr(float(Si.real)), repr(float(Si.imag))])
    info = {"scenario": result.scenario, "controller": result.controller, "Ta_s": result.Ta,
            "definition": "S = after/injected at the summing point (ISO 14839-3), docs/design.md section 11",
            "zones": {name: limit for name, limit in ISO_ZONES}, "settings": result.settings,
            "table": margins_table(result)}
    paths["json"].write_text(json.dumps(info, indent=2, allow_nan=True) + "\n")
    paths["md"].write_text(f"# Sensitivity margins: {result.controller} ({result.scenario}), "
                           f"Ta = {result.Ta * 1e3:g} ms\n\n{markdown_table(result)}\n")
    plot_sensitivity(result, paths["png"])
    return paths


def run_margins(scenario: str | Path, out: Path | str, fmu_dir: Path | str | None = None,
                **options: Any) -> tuple[MarginsResult, dict[str, Path]]:
    """:func:`measure_margins` and :func:`write_margins` into ``<out>/margins-<scenario name>``."""
    result = measure_margins(scenario, fmu_dir, **options)
    return result, write_margins(result, Path(out) / f"margins-{result.scenario}")
