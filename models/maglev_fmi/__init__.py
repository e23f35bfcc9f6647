"""Generic FMI 2.0 co-simulation adapter on top of PythonFMU (no physics here).

Every FMU of the project is a subclass of :class:`ModelSlave`.  The package, by job:

* :mod:`maglev_fmi.slave`: :class:`ModelSlave`, its hooks, the FMI entry points and how a
  refusal reaches the host (module docstring there);
* :mod:`maglev_fmi.declaration`: an FMU's interface (parameters, ports, sampling period),
  declared once;
* :mod:`maglev_fmi.states`: the FMI state machine, declared once (also for the native wrapper);
* :mod:`maglev_fmi.access`: ``fmi2Get*``/``fmi2Set*``, planned once per list of value references;
* :mod:`maglev_fmi.fmu_state`: FMU states and the check of deserialized bytes;
* :mod:`maglev_fmi.variables`: variable declarations, kinds, causalities;
* :mod:`maglev_fmi.units`: the unit definitions;
* :mod:`maglev_fmi.bundle`: the fingerprints of the bundled modules;
* :mod:`maglev_fmi.errors`: the errors of refused calls, and message formatting;
* :mod:`maglev_fmi.refcount`: the compensation of PythonFMU 0.7's stray reference release.
"""
from __future__ import annotations

from .bundle import BUNDLE_FILE, bundle_listing, parse_bundle_listing, read_bundle
from .declaration import FmuDeclaration, Port
from .errors import (
    FmiCallError,
    FmiStateError,
    InitializationError,
    RestoreError,
    StepSizeError,
    VariableAccessError,
    VariableTypeError,
    fmi_log_escape,
)
from .refcount import pin_slave_module
from .slave import ModelSlave
from .units import UNIT_DEFINITIONS
from .variables import VariableDecl

__all__ = ["ModelSlave", "FmuDeclaration", "Port", "VariableDecl",
           "UNIT_DEFINITIONS", "pin_slave_module", "FmiCallError",
           "FmiStateError", "VariableAccessError", "VariableTypeError", "StepSizeError",
           "InitializationError", "RestoreError", "BUNDLE_FILE", "fmi_log_escape", "read_bundle", "bundle_listing",
           "parse_bundle_listing"]
