"""PythonFMU 0.7's stray reference release, compensated.

PythonFMU 0.7 releases one reference it does not own to the slave module's ``__dict__`` in
every ``fmi2Instantiate``; :func:`pin_slave_module` (called by every slave script at import)
and :class:`maglev_fmi.ModelSlave` (at each instantiation) add it back, so an FMU can be
instantiated any number of times in one process, in any host.
"""
from __future__ import annotations

import ctypes
import sys

__all__ = ["pin_slave_module"]


def pin_slave_module(module_name: str) -> None:
    """Add one reference to the module's ``__dict__`` (see the module docstring).

    Each slave script calls this once at import; :class:`ModelSlave` calls it on every
    instantiation.  Where the reference is not released by the host (a build, a test), this
    leaks one reference to a module dictionary that lives as long as the process anyway.
    """
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))
