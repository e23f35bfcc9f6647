"""The one mathematical model of the electromagnetically levitated rotating shaft.

Paper: J. von Loewis, J. Rudolph, F. Woittennek, "Discrete-time flatness-based control of
an electromagnetically levitated rotating shaft".  Each equation is one scalar function that
runs as Python or compiled by numba (:mod:`maglev_shaft._jit`), in the module named by what it
holds (:mod:`maglev_shaft.model` lists them); no FMI, no I/O.  Bundled into every FMU of the
project; :data:`MODEL_SHA256` fingerprints the bundled sources so that a co-simulation master
can refuse FMUs built from different physics.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

# every module now: FMUs in one process share this package, and the FMU that imported it first
# may have had its folder removed by the host before another FMU needs a module of it
from . import (  # noqa: F401
    allocation,
    amplifier,
    arrays,
    contact,
    dynamics,
    filters,
    geometry,
    layout,
    magnetics,
    rigid_body,
    status,
)
from .contact import BACKUP_SPECS, BackupBearings
from .geometry import POSITION_SENSORS, RADIAL_SENSORS, SENSOR_NAMES, SENSOR_SIGNALS, SENSOR_UNITS
from .model import N_COILS, N_PAIRS, N_Q, Q_INDEX, ShaftModel
from .parameters import COILS, PAIRS, PARAMETER_SPECS, ParameterError, ParameterSpec, ShaftParameters
from .status import AirGapClosedError, SimulationError


def _fingerprint() -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    for f in sorted(here.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes().replace(b"\r\n", b"\n"))
    return h.hexdigest()


#: SHA-256 of this package's sources (file names and contents).
MODEL_SHA256: str = _fingerprint()

__all__ = [
    "AirGapClosedError", "BACKUP_SPECS", "BackupBearings", "COILS", "MODEL_SHA256", "N_COILS",
    "N_PAIRS", "N_Q", "PAIRS", "PARAMETER_SPECS", "POSITION_SENSORS", "ParameterError", "ParameterSpec",
    "Q_INDEX", "RADIAL_SENSORS", "SENSOR_NAMES", "SENSOR_SIGNALS", "SENSOR_UNITS", "ShaftModel", "ShaftParameters",
    "SimulationError",
]
