"""Every work-around the master needs for FMUs built with PythonFMU 0.7, in one place.

PythonFMU runs an FMU's Python slave inside the host's process.  In a Python host (this
master) the FMUs share the host's interpreter, which exposes defects that a C host never
sees.  Each function here names the symptom it prevents; ``tests/orchestrator/test_pythonfmu_quirks.py``
checks each one.

* :func:`add_slave_module_reference`: the second instance of an FMU in one process finds a
  freed slave module (``module has no attribute ...``) or crashes the process.
* :func:`keep_after_fatal`: freeing an instance that returned ``fmi2Fatal`` corrupts the
  interpreter (a segmentation fault later, in an unrelated call).
* :func:`logged_initialization_error`: a slave that fails in ``fmi2ExitInitializationMode``
  can only log the error (an error status corrupts the host), and the run would go on.
* :func:`remove_resources_from_sys_path`: the deleted ``resources`` folders of finished runs
  stay on ``sys.path``.
* :func:`share_installed_packages`: modules imported from a run's temporary folder outlive
  the folder (tracebacks and :mod:`inspect` then point at deleted files).

The work-arounds that must run inside the FMU, in any host, are built into it instead: the
generated entry module (:mod:`orchestrator.fmu_build.embedding`) and the native wrapper
(:mod:`orchestrator.fmu_build.native_build`, ``docs/native_wrapper.md``); those of the slaves
themselves are in :mod:`maglev_fmi`.
"""
from __future__ import annotations

import ctypes
import importlib
import importlib.util
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import FmuCallError
from .fmu_interface import FmuInterface

__all__ = ["is_pythonfmu", "add_slave_module_reference", "share_installed_packages",
           "keep_after_fatal", "LEAKED", "logged_initialization_error",
           "remove_resources_from_sys_path"]

log = logging.getLogger(__name__)

#: The objects of instances that must never be freed (:func:`keep_after_fatal`).
LEAKED: list[Any] = []


def is_pythonfmu(iface: FmuInterface) -> bool:
    """True if the FMU's ``generationTool`` is PythonFMU."""
    return iface.generation_tool.lower().startswith("pythonfmu")


def share_installed_packages(resources: Path) -> None:
    """Import installed copies of the Python packages an FMU bundles, where byte-identical.

    PythonFMU imports an FMU's packages from its extracted ``resources`` folder, a new
    temporary folder per run that the master deletes after the run.  A bundled package whose
    ``*.py`` files are identical to those of an importable installed package of the same name
    is imported from the installation instead (the shared interpreter then uses it for the
    FMU, exactly the same code).  Anything else (a differing or missing installed package) is
    left to the FMU.

    Symptom prevented: a process that runs several scenarios (``orchestrate paper``, sweeps)
    keeps modules whose source files were deleted with the first run's folder, so tracebacks
    and :mod:`inspect` show no source.  The compiled kernels do not depend on it (they are
    found by content, :mod:`maglev_shaft._jit`).
    """
    for pkg_dir in sorted(resources.glob("maglev_*")):
        name = pkg_dir.name
        if name in sys.modules or not (pkg_dir / "__init__.py").is_file():
            continue
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.submodule_search_locations:
            continue
        installed = Path(list(spec.submodule_search_locations)[0])
        if installed.resolve() == pkg_dir.resolve():
            continue
        bundled = {f.name: f.read_bytes() for f in pkg_dir.glob("*.py")}
        mine = {f.name: f.read_bytes() for f in installed.glob("*.py")}
        if bundled == mine:
            try:
                importlib.import_module(name)
            except Exception:  # the FMU then imports its own copy
                log.debug("import of installed %s failed", name, exc_info=True)


def add_slave_module_reference(unzipdir: Path, iface: FmuInterface) -> None:
    """Compensate a reference-count bug of PythonFMU 0.7 before instantiating its FMUs.

    PythonFMU 0.7's ``fmi2Instantiate`` (``findClass``) calls ``Py_DECREF`` on the slave
    module's ``__dict__``, a borrowed reference, once per instantiation.  In a Python host
    the module stays in ``sys.modules`` (shared interpreter), so the second instance of an
    FMU in a process finds a freed module (``module has no attribute ...``) or crashes.
    This imports the slave module (as PythonFMU is about to) and adds the missing reference.
    With a PythonFMU that has no such bug it leaks one reference to a module dict.
    Nothing happens for an FMU not built with PythonFMU.
    """
    if not is_pythonfmu(iface):
        return
    resources = unzipdir / "resources"
    marker = resources / "slavemodule.txt"
    if not marker.is_file():
        return
    name = marker.read_text(encoding="utf-8").strip().splitlines()[0].strip()
    module = sys.modules.get(name)
    if module is None:
        share_installed_packages(resources)
        entry = str(resources)
        sys.path.insert(0, entry)
        try:
            module = importlib.import_module(name)
        except Exception:  # let the FMU report its own import error
            log.debug("pre-import of PythonFMU slave module %s failed", name, exc_info=True)
            return
        finally:
            if entry in sys.path:
                sys.path.remove(entry)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


def keep_after_fatal(iface: FmuInterface, fatal: bool, *objects: Any) -> bool:
    """Keep a failed PythonFMU instance alive instead of freeing it; True if it was kept.

    A PythonFMU 0.7 instance that returned ``fmi2Fatal`` (a Python exception in the slave)
    releases the slave class, instance and log list a second time in ``fmi2FreeInstance``,
    which corrupts the host interpreter (a segmentation fault later).  Its ``objects`` (the
    FMPy object, log sink, callbacks) go to :data:`LEAKED` instead, which is harmless for a
    run that failed anyway.
    """
    if not (fatal and is_pythonfmu(iface)):
        return False
    LEAKED.append(objects)
    return True


def logged_initialization_error(label: str, instance: str,
                                logged_error: str | None) -> FmuCallError | None:
    """The error of an instance that logged an error in ``fmi2ExitInitializationMode``.

    A PythonFMU 0.7 slave cannot return an error status from ``fmi2ExitInitializationMode``
    without corrupting the host, so our slaves (:mod:`maglev_fmi`) log the error and refuse
    every step.  The master fails on the logged error, before the first step; ``None`` if
    nothing was logged.
    """
    if logged_error is None:
        return None
    return FmuCallError(
        f"{label} failed during initialization: fmi2ExitInitializationMode logged an error: "
        f"{logged_error.strip().splitlines()[0]}",
        instance=instance, function="fmi2ExitInitializationMode", status=None, time=None,
        fmu_message=logged_error)


def remove_resources_from_sys_path(unzipdirs: Sequence[Path]) -> None:
    """Drop the ``resources`` folders PythonFMU put on ``sys.path`` (they are deleted after
    the run; left there, every later import would search them)."""
    dead = {str(d / "resources") for d in unzipdirs}
    sys.path[:] = [p for p in sys.path if p not in dead]
