"""Per-call cost of an FMU's native FMI wrapper, measured with ctypes (not a test).

Usage::

    python tests/c_host/percall.py A.fmu [B.fmu ...] [--calls N] [--repeat R]

Every FMU (e.g. ShaftPlantCurrent built with PythonFMU's binary and with ours) is extracted,
loaded with ``ctypes.CDLL`` (which, like FMPy, releases the GIL around each call),
instantiated, initialized with the default start values, and then timed in the same process:

* ``fmi2GetReal`` of 0 and of 7 variables (the plant's position outputs),
* ``fmi2SetReal`` of 14 variables (the plant's inputs, values kept as they are),
* ``fmi2DoStep`` of 1e-4 s at consecutive communication points, the shaft held at the
  centre by a disturbance force ``F_dist_y = m g`` (no contact with the backup bearings),
* ``fmi2GetVersion``: the cost of a ctypes call into the library (no Python there), the
  baseline to subtract.

Each figure is the median over ``--repeat`` rounds of the mean of ``--calls`` calls, in
microseconds.  Results are printed as a table (logging, one line per FMU and call).
"""
from __future__ import annotations

import argparse
import ctypes
import logging
import statistics
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Callable

from fmpy import read_model_description

from orchestrator.stdlib_host import LOGGER, Callbacks

log = logging.getLogger("percall")

PLANT_OUTPUTS = ("X", "Y_mv", "Y_mh", "Z_mv", "Z_mh", "omega", "phi")
PLANT_INPUTS = ("i_x_p", "i_x_n", "i_vy_p", "i_vy_n", "i_hy_p", "i_hy_n", "i_vz_p", "i_vz_n",
                "i_hz_p", "i_hz_n", "D_phi", "F_dist_x", "F_dist_y", "F_dist_z")

@LOGGER
def _print_log(_env: int, name: bytes, status: int, category: bytes, message: bytes) -> None:
    log.info("[%s|%d|%s] %s", name.decode(), status, (category or b"").decode(),
             (message or b"").decode(errors="replace"))


def _timed(fn: Callable[[], int], calls: int, repeat: int) -> float:
    """Median over ``repeat`` rounds of the mean time of one call, in microseconds."""
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        for _ in range(calls):
            fn()
        rounds.append((time.perf_counter_ns() - t0) / calls / 1e3)
    return statistics.median(rounds)


def measure(fmu: Path, folder: Path, calls: int, repeat: int) -> dict[str, float]:
    """Time the calls of the module docstring for one FMU extracted into ``folder``."""
    md = read_model_description(str(fmu))
    assert md.coSimulation is not None and md.guid is not None
    ident = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    lib = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{ident}.so"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    callbacks = Callbacks(_print_log, None, None, None, None)
    c = lib.fmi2Instantiate(b"timing", 1, md.guid.encode(), (folder / "resources").as_uri().encode(),
                            ctypes.byref(callbacks), 0, 0)
    if not c:
        raise RuntimeError(f"{fmu}: fmi2Instantiate failed")
    comp = ctypes.c_void_p(c)
    for name in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate"):
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double,
                                        ctypes.c_double, ctypes.c_int, ctypes.c_double]
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    lib.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.fmi2SetReal.argtypes = lib.fmi2GetReal.argtypes
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    lib.fmi2GetVersion.restype = ctypes.c_char_p
    assert lib.fmi2SetupExperiment(comp, 0, 0.0, 0.0, 0, 0.0) == 0
    assert lib.fmi2EnterInitializationMode(comp) == 0
    assert lib.fmi2ExitInitializationMode(comp) == 0

    out_vr = (ctypes.c_uint * 7)(*(vr[n] for n in PLANT_OUTPUTS))
    out_val = (ctypes.c_double * 7)()
    in_vr = (ctypes.c_uint * 14)(*(vr[n] for n in PLANT_INPUTS))
    in_val = (ctypes.c_double * 14)()
    assert lib.fmi2GetReal(comp, in_vr, 14, in_val) == 0      # keep the current input values
    # hold the shaft where it is (a force m g at G against gravity): no backup-bearing contact
    mass = (ctypes.c_double * 1)()
    assert lib.fmi2GetReal(comp, (ctypes.c_uint * 1)(vr["m"]), 1, mass) == 0
    in_val[PLANT_INPUTS.index("F_dist_y")] = mass[0] * 9.81
    get, put, step, version = lib.fmi2GetReal, lib.fmi2SetReal, lib.fmi2DoStep, lib.fmi2GetVersion
    h = 1e-4
    clock = {"t": 0.0}

    def do_step() -> int:
        t = clock["t"]
        clock["t"] = t + h
        return step(comp, t, h, 1)

    result = {
        "ctypes call (fmi2GetVersion)": _timed(version, calls, repeat),
        "fmi2GetReal, 0 variables": _timed(lambda: get(comp, out_vr, 0, out_val), calls, repeat),
        "fmi2GetReal, 7 variables": _timed(lambda: get(comp, out_vr, 7, out_val), calls, repeat),
        "fmi2SetReal, 14 variables": _timed(lambda: put(comp, in_vr, 14, in_val), calls, repeat),
        "fmi2DoStep (plant, 1e-4 s)": _timed(do_step, max(calls // 10, 100), repeat),
    }
    assert get(comp, out_vr, 7, out_val) == 0
    assert lib.fmi2Terminate(comp) == 0
    lib.fmi2FreeInstance(comp)
    return result


def main() -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("fmus", nargs="+", type=Path)
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    with tempfile.TemporaryDirectory(prefix="percall_") as tmp:
        results = {}
        for i, fmu in enumerate(args.fmus):
            results[fmu] = measure(fmu, Path(tmp) / str(i), args.calls, args.repeat)
        for fmu, res in results.items():
            for what, us in res.items():
                log.info("%-44s %-30s %8.3f us", str(fmu), what, us)


if __name__ == "__main__":
    main()
