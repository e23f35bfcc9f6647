"""What the building interpreter offers for FMUs that load outside Python (C hosts).

:func:`detect_host_support` finds the shared ``libpython`` of this interpreter, the
``patchelf`` executable and the folders of the packages the slaves import at run time.
"""
from __future__ import annotations

import functools
import importlib.util
import logging
import shutil
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

__all__ = ["RUNTIME_PACKAGES", "HostSupport", "detect_host_support"]

log = logging.getLogger("orchestrator.fmu_build.embedding")

#: Third-party packages the slaves import at run time (PythonFMU itself is bundled into the FMU);
#: numba is optional (without it the kernels run as plain Python).
RUNTIME_PACKAGES: tuple[str, ...] = ("numpy", "numba", "llvmlite")

@dataclass(frozen=True)
class HostSupport:
    """What the build records so that FMUs load outside Python.

    Attributes
    ----------
    libpython : Path or None
        Shared Python runtime of the building interpreter (``None``: none found).
    patchelf : Path or None
        The ``patchelf`` executable (``None``: not installed).
    site_dirs : tuple[str, ...]
        Folders holding :data:`RUNTIME_PACKAGES` in the building environment.
    python_version : tuple[int, int]
        Major and minor version of the building interpreter.
    """

    libpython: Path | None
    patchelf: Path | None
    site_dirs: tuple[str, ...]
    python_version: tuple[int, int]

    @property
    def patches_binaries(self) -> bool:
        """True if the Linux binaries get the ``libpython`` entry (C hosts supported)."""
        return self.libpython is not None and self.patchelf is not None and sys.platform.startswith("linux")


def _find_libpython() -> Path | None:
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    if not soname.startswith("libpython") or ".so" not in soname:
        return None
    for folder in (libdir, sysconfig.get_config_var("LIBPL") or ""):
        candidate = Path(folder) / soname
        if folder and candidate.is_file():
            return candidate
    return None


def _find_patchelf() -> Path | None:
    scripts = Path(sysconfig.get_path("scripts")) / "patchelf"
    if scripts.is_file():
        return scripts
    beside = Path(sys.executable).parent / "patchelf"
    if beside.is_file():
        return beside
    found = shutil.which("patchelf")
    return Path(found) if found else None


def _site_dirs(packages: tuple[str, ...]) -> tuple[str, ...]:
    dirs: list[str] = []
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        folder = str(Path(next(iter(spec.submodule_search_locations))).resolve().parent)
        if folder not in dirs:
            dirs.append(folder)
    return tuple(dirs)


@functools.lru_cache(maxsize=1)
def detect_host_support() -> HostSupport:
    """Inspect the building interpreter once; warns (once) if C hosts will not be supported."""
    support = HostSupport(libpython=_find_libpython(), patchelf=_find_patchelf(),
                          site_dirs=_site_dirs(RUNTIME_PACKAGES),
                          python_version=(sys.version_info[0], sys.version_info[1]))
    if sys.platform.startswith("linux") and not support.patches_binaries:
        missing = ("a shared libpython for this interpreter" if support.libpython is None
                   else "the patchelf executable (pip install patchelf)")
        log.warning("FMU binaries are built without a libpython entry (%s not found): the "
                    "FMUs load in Python hosts (FMPy, libcosimpy) but C hosts need "
                    "LD_PRELOAD=<libpython>", missing)
    return support
