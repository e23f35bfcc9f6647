"""Compile the FMUs' own native FMI wrapper (``orchestrator/fmu_build/native/*.c``) at build time.

PythonFMU 0.7's Linux binary is replaced, where a C compiler exists, by two shared objects
of our own in ``binaries/linux64/`` (design and reasons: ``docs/native_wrapper.md``):

* ``<modelIdentifier>.so``, the *loader* (``native/loader.c``): exports every FMI 2.0
  co-simulation function and references no Python symbol, so any host can ``dlopen`` it with
  ``RTLD_NOW | RTLD_LOCAL``.  At the first ``fmi2Instantiate`` it makes a Python runtime's
  symbols global (the host's interpreter, else ``libpython3.X`` from ``MAGLEV_LIBPYTHON``, the
  soname, or the path recorded here if that path is safe) and loads the bridge;
* ``<modelIdentifier>.python.so``, the *bridge* (``native/bridge.c``): compiled against
  ``Python.h`` with the Python symbols left undefined, like an extension module; runs the
  PythonFMU slave class, enforces the FMI 2.0 state machine and maps Python exceptions to
  ``fmi2Error``.

The output is byte-reproducible: the sources are copied to fixed names in a temporary folder,
compiled there with ``-ffile-prefix-map`` and without debug information, and nothing depends
on time.  Where no compiler (or no ``Python.h``) exists, :func:`build_native_binaries` logs a
warning and returns ``None``; the build then keeps PythonFMU's binary (see
:func:`orchestrator.fmu_build.embedding.prepare_for_hosts`).  Set ``MAGLEV_NATIVE_WRAPPER=0`` to force
that fallback.

Its per-call cost against PythonFMU's binary is measured by ``tests/c_host/percall.py``
(table and method in ``docs/native_wrapper.md``).
"""
from __future__ import annotations

import logging
import os
import platform
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from .host_support import HostSupport

__all__ = ["NATIVE_SOURCE_DIR", "FMI3_BINARIES", "bridge_file_name", "find_compiler",
           "build_native_binaries", "build_fmi3_loader"]

log = logging.getLogger(__name__)

#: Folder of the C sources (package data of :mod:`orchestrator`).
NATIVE_SOURCE_DIR: Path = Path(__file__).resolve().parent / "native"

_SOURCES = ("maglev_fmi2.h", "maglev_fmi3.h", "fmi_log_escape.h", "fmi_states.h", "loader.c",
            "loader_fmi3.c", "bridge.c")
#: the binaries folder of an FMI 3.0 FMU on Linux x86-64 (FMI 3.0 section 2.5.1.1, platform tuple)
FMI3_BINARIES = "binaries/x86_64-linux"
_COMMON_FLAGS = ("-std=c11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall",
                 "-Wextra", "-Werror")


def bridge_file_name(model_identifier: str) -> str:
    """File name of the bridge next to ``<model_identifier>.so``."""
    return f"{model_identifier}.python.so"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc``, else ``gcc`` on ``PATH``; ``None`` if none."""
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def _c_string(text: str) -> str:
    """``text`` as a C string literal for ``-D`` (quoted, backslashes and quotes escaped)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _compile(cc: str, folder: Path, source: str, output: str, flags: list[str]) -> None:
    cmd = [cc, *_COMMON_FLAGS, f"-ffile-prefix-map={folder}=.", "-I.", *flags, "-o", output,
           source]
    done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {source} failed ({' '.join(cmd)}):\n{done.stderr.strip()}")


def build_native_binaries(model_identifier: str, support: HostSupport, *,
                          libpython_soname: str | None = None,
                          recorded_libpython: str | None = None,
                          fmi3: bool = False) -> dict[str, bytes] | None:
    """Compile loader and bridge for one FMU.

    Parameters
    ----------
    model_identifier : str
        The FMU's ``modelIdentifier`` (also the slave class's name).
    support : HostSupport
        What :func:`orchestrator.fmu_build.host_support.detect_host_support` found: the Python version and
        the building interpreter's ``libpython`` (recorded as the last fallback path).
    libpython_soname, recorded_libpython : str, optional
        Override the soname the loader searches for and the recorded absolute path (``""``:
        none); for tests of the loader's search.
    fmi3 : bool, optional
        Only the loader, compiled with ``MAGLEV_FMI3`` (it exports the FMI 3.0 co-simulation
        interface, ``native/loader_fmi3.c``), as ``binaries/x86_64-linux/<id>.so``; the bridge
        is the same for both versions (see :func:`build_fmi3_loader`).

    Returns
    -------
    dict[str, bytes] or None
        ``{archive path: content}`` of ``binaries/linux64/<id>.so`` and of the bridge, or
        ``None`` (a warning is logged) if this is not Linux x86-64, no C compiler or no
        ``Python.h`` is found, or ``MAGLEV_NATIVE_WRAPPER=0``.

    Raises
    ------
    RuntimeError
        If a compiler exists but compilation fails (a defect to fix, not to fall back from).
    """
    if os.environ.get("MAGLEV_NATIVE_WRAPPER", "1") == "0":
        log.warning("MAGLEV_NATIVE_WRAPPER=0: %s keeps PythonFMU's binary", model_identifier)
        return None
    if not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "amd64"):
        return None
    cc = find_compiler()
    include = Path(sysconfig.get_paths()["include"])
    if cc is None or not (include / "Python.h").is_file():
        missing = "no C compiler (cc/gcc)" if cc is None else f"no Python.h in {include}"
        log.warning("%s: %s, so the FMU keeps PythonFMU's native binary (no FMI state machine, "
                    "Python exceptions become fmi2Fatal, possible abort at process exit)",
                    model_identifier, missing)
        return None
    major, minor = support.python_version
    version = f"{major}.{minor}"
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    if not (soname.startswith("libpython") and ".so" in soname):
        soname = f"libpython{version}.so.1.0"
    soname = libpython_soname if libpython_soname is not None else soname
    recorded = str(support.libpython) if support.libpython is not None else ""
    recorded = recorded_libpython if recorded_libpython is not None else recorded
    bridge = bridge_file_name(model_identifier)
    with tempfile.TemporaryDirectory(prefix="maglev_native_") as tmp:
        folder = Path(tmp)
        for name in _SOURCES:
            shutil.copyfile(NATIVE_SOURCE_DIR / name, folder / name)
        ident = f"-DMAGLEV_MODEL_IDENTIFIER={_c_string(model_identifier)}"
        _compile(cc, folder, "loader.c", "loader.so",
                 [ident, f"-DMAGLEV_BRIDGE_FILE={_c_string(bridge)}",
                  f"-DMAGLEV_PY_VERSION={_c_string(version)}",
                  f"-DMAGLEV_LIBPYTHON_SONAME={_c_string(soname)}",
                  f"-DMAGLEV_LIBPYTHON_BUILD={_c_string(recorded)}",
                  *(["-DMAGLEV_FMI3"] if fmi3 else []),
                  "-Wl,-z,defs", "-ldl", "-lpthread"])
        if fmi3:
            return {f"{FMI3_BINARIES}/{model_identifier}.so": (folder / "loader.so").read_bytes()}
        # the include folder enters the command line only, never the output (no -g)
        _compile(cc, folder, "bridge.c", "bridge.so", [ident, f"-I{include}", "-lm"])
        return {f"binaries/linux64/{model_identifier}.so": (folder / "loader.so").read_bytes(),
                f"binaries/linux64/{bridge}": (folder / "bridge.so").read_bytes()}


def build_fmi3_loader(model_identifier: str, support: HostSupport) -> bytes:
    """The FMI 3.0 loader of one FMU (:func:`build_native_binaries` with ``fmi3=True``).

    Raises
    ------
    RuntimeError
        If it cannot be compiled here (no C compiler or ``Python.h``, not Linux x86-64,
        ``MAGLEV_NATIVE_WRAPPER=0``): an FMI 3.0 variant needs our wrapper (PythonFMU's binary
        is FMI 2.0 only).
    """
    built = build_native_binaries(model_identifier, support, fmi3=True)
    if built is None:
        raise RuntimeError(f"{model_identifier}: the FMI 3.0 variant needs the project's native "
                           "wrapper, which cannot be compiled here (a C compiler and Python.h on "
                           "Linux x86-64, MAGLEV_NATIVE_WRAPPER not 0)")
    return built[f"{FMI3_BINARIES}/{model_identifier}.so"]
