"""Parameter set of the levitated-shaft model (paper section 2, docs/design.md section 6).

The paper gives no numbers.  The defaults below are *estimates* chosen so that the
simulations reproduce the magnitudes of the paper's figures (hover current about
1.45 A per ``v`` coil, Fig. 2 peaks of 4-6 A, Fig. 4 currents below 7 A at
``|u| <= 300 V``).  Every value is SI and every one is exposed as an FMU parameter.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Iterable, Mapping

__all__ = [
    "COILS",
    "PAIRS",
    "ParameterError",
    "ParameterSpec",
    "ShaftParameters",
    "PARAMETER_SPECS",
]

#: The ten coils, ``p`` pulls in the positive, ``n`` in the negative axis direction.
COILS: tuple[str, ...] = (
    "x_p", "x_n", "vy_p", "vy_n", "hy_p", "hy_n", "vz_p", "vz_n", "hz_p", "hz_n",
)
#: The five coil pairs; pair ``j`` is made of coils ``2 j`` (p) and ``2 j + 1`` (n).
PAIRS: tuple[str, ...] = ("x", "vy", "hy", "vz", "hz")

_RADIAL = tuple(c for c in COILS if not c.startswith("x"))


class ParameterError(ValueError):
    """A parameter value is impossible (non-finite, non-positive, inconsistent)."""


@dataclass(frozen=True)
class ParameterSpec:
    """Metadata of one scalar model parameter (mirrors an FMI ``ScalarVariable``)."""

    name: str
    default: float
    unit: str
    description: str
    positive: bool = True


def _coil_specs() -> list[ParameterSpec]:
    specs: list[ParameterSpec] = []
    for c in COILS:
        radial = c in _RADIAL
        specs.append(ParameterSpec(
            f"k_{c}", 3.8e-6 if radial else 9.5e-6, "N.m2/A2",
            f"force constant k of coil {c} in F = k i^2/(sigma - s)^2, eq. (2) (estimate)"))
    for c in COILS:
        radial = c in _RADIAL
        specs.append(ParameterSpec(
            f"sigma_{c}", 0.5e-3 if radial else 1.0e-3, "m",
            f"nominal air gap sigma of coil {c} at the centre position, eq. (2) (estimate)"))
    for c in COILS:
        radial = c in _RADIAL
        specs.append(ParameterSpec(
            f"R_{c}", 1.0 if radial else 1.2, "Ohm",
            f"winding resistance R of coil {c}, eq. (31) (estimate)"))
    return specs


#: Every scalar parameter of the shaft model, in FMU order.
PARAMETER_SPECS: tuple[ParameterSpec, ...] = tuple([
    ParameterSpec("m", 6.0, "kg", "shaft mass m, eq. (1a)-(1c) (estimate)"),
    ParameterSpec("Theta1", 3.0e-3, "kg.m2", "polar moment of inertia Theta1 about the spin axis x, eq. (1f) (estimate)"),
    ParameterSpec("Theta2", 5.5e-2, "kg.m2", "transverse moment of inertia Theta2 about y and z through G, eq. (1d)/(1e) (estimate)"),
    ParameterSpec("l_fv", 0.11, "m", "distance from G to the force plane of bearing v, eq. (1), (3) (estimate)"),
    ParameterSpec("l_fh", 0.13, "m", "distance from G to the force plane of bearing h, eq. (1), (3) (estimate)"),
    ParameterSpec("l_mv", 0.135, "m", "distance from G to the sensor plane v, eq. (4) (estimate)"),
    ParameterSpec("l_mh", 0.155, "m", "distance from G to the sensor plane h, eq. (4) (estimate)"),
    ParameterSpec("g_x", 0.0, "m/s2", "gravity component along x", positive=False),
    ParameterSpec("g_y", -9.81, "m/s2", "gravity component along y (vertical)", positive=False),
    ParameterSpec("g_z", 0.0, "m/s2", "gravity component along z", positive=False),
    *_coil_specs(),
])

_SPEC_BY_NAME = {s.name: s for s in PARAMETER_SPECS}


@dataclass(frozen=True)
class ShaftParameters:
    """Physical parameters of the shaft and its ten electromagnets (SI units).

    Attributes
    ----------
    m, Theta1, Theta2 : float
        Mass [kg] and moments of inertia [kg m^2] of eq. (1).
    l_fv, l_fh : float
        Distances [m] from the centre of mass G to the bearing (force) planes, eqs. (1), (3).
    l_mv, l_mh : float
        Distances [m] from G to the sensor planes, eq. (4).
    g_x, g_y, g_z : float
        Gravity [m/s^2] in the space-fixed frame.
    k, sigma, R : tuple of float
        Per coil (order :data:`COILS`): force constant [N m^2/A^2] of eq. (2), nominal
        gap [m] of eq. (2), winding resistance [Ohm] of eq. (31).
    """

    m: float = 6.0
    Theta1: float = 3.0e-3
    Theta2: float = 5.5e-2
    l_fv: float = 0.11
    l_fh: float = 0.13
    l_mv: float = 0.135
    l_mh: float = 0.155
    g_x: float = 0.0
    g_y: float = -9.81
    g_z: float = 0.0
    k: tuple[float, ...] = field(default_factory=lambda: tuple(_SPEC_BY_NAME[f"k_{c}"].default for c in COILS))
    sigma: tuple[float, ...] = field(default_factory=lambda: tuple(_SPEC_BY_NAME[f"sigma_{c}"].default for c in COILS))
    R: tuple[float, ...] = field(default_factory=lambda: tuple(_SPEC_BY_NAME[f"R_{c}"].default for c in COILS))

    def __post_init__(self) -> None:
        for name in ("k", "sigma", "R"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != len(COILS):
                raise ParameterError(f"{name} needs {len(COILS)} values (one per coil {COILS}), got {len(value)}")
            object.__setattr__(self, name, value)
        self.validate()

    # -- flat name <-> structured value -------------------------------------------------
    def to_flat(self) -> dict[str, float]:
        """Return ``{FMU parameter name: value}`` for every entry of :data:`PARAMETER_SPECS`."""
        out: dict[str, float] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                out.update({f"{f.name}_{c}": v for c, v in zip(COILS, value)})
            else:
                out[f.name] = float(value)
        return out

    @classmethod
    def from_flat(cls, values: Mapping[str, float]) -> "ShaftParameters":
        """Build a parameter set from flat FMU names; unknown names are an error.

        Raises
        ------
        ParameterError
            For an unknown name or an impossible value.
        """
        unknown = sorted(set(values) - set(_SPEC_BY_NAME))
        if unknown:
            raise ParameterError(f"unknown shaft parameter(s): {', '.join(unknown)}")
        merged = cls().to_flat()
        merged.update({k: float(v) for k, v in values.items()})
        kwargs: dict[str, object] = {}
        for f in fields(cls):
            if f.name in ("k", "sigma", "R"):
                kwargs[f.name] = tuple(merged[f"{f.name}_{c}"] for c in COILS)
            else:
                kwargs[f.name] = merged[f.name]
        return cls(**kwargs)  # type: ignore[arg-type]

    def with_values(self, **changes: float) -> "ShaftParameters":
        """Copy with some flat-named values changed (``k_x_p=...``, ``m=...``)."""
        flat = self.to_flat()
        flat.update(changes)
        return ShaftParameters.from_flat(flat)

    def validate(self) -> None:
        """Check that every value is finite and, where physical, positive.

        Raises
        ------
        ParameterError
            Naming the first offending parameter and its value.
        """
        for name, value in self.to_flat().items():
            spec = _SPEC_BY_NAME[name]
            if not math.isfinite(value):
                raise ParameterError(f"parameter {name} = {value!r} is not finite")
            if spec.positive and value <= 0.0:
                raise ParameterError(f"parameter {name} = {value!r} must be > 0 [{spec.unit}]")
        if self.l_fv + self.l_fh <= 0.0:
            raise ParameterError("bearing distances l_fv + l_fh must be > 0")


def parameter_names() -> Iterable[str]:
    """Names of all model parameters in FMU order."""
    return (s.name for s in PARAMETER_SPECS)

