"""The units of the project's FMI variables, as SI base-unit exponents."""
from __future__ import annotations

__all__ = ["UNIT_DEFINITIONS"]


#: SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) and factor of every unit we use,
#: written to ``<UnitDefinitions>`` of ``modelDescription.xml`` by the build.
UNIT_DEFINITIONS: dict[str, dict[str, float]] = {
    "1": {},
    "m": {"m": 1},
    "um": {"m": 1, "factor": 1e-6},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "A": {"A": 1},
    "mA": {"A": 1, "factor": 1e-3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V.s": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m2/A2": {"kg": 1, "m": 3, "s": -2, "A": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "Hz": {"s": -1},
    "T": {"kg": 1, "s": -2, "A": -1},
    "m2": {"m": 2},
    # a noise density m/sqrt(Hz) = m s^(1/2) has no integer SI exponents: a Unit without BaseUnit
    "m/Hz0.5": {},
}
