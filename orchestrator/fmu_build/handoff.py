"""Check an FMU before handing it over (``orchestrate check FMU ...``).

An FMU of this project needs, at the target, a Python runtime of the minor version it was built
for; the default build also needs numpy (and numba for compiled kernels) in that runtime, a
portable build (``orchestrate build --portable``) carries them.  :func:`check_fmu` tells which
of the two an FMU is and proves it by running it where nothing but the runtime's standard
library is importable:

1. the archive (:func:`orchestrator.archives.check_archive`: no absolute, ``..`` or link
   entries, bounded size; refused before anything is extracted), ``fmpy.validate_fmu`` (the
   model description and the archive are well formed), and every shipped numba cache file
   (:func:`orchestrator.fmu_build.kernel_pickles.scan_archive`): a pickle naming a global outside
   numba's own is a problem;
2. the boot data (``resources/fmuboot.json``, read by the boot module): the Python version it
   was built for and the folders it may import from, recorded at build time; and whether it
   carries its packages (``resources/site-packages/``);
3. a fresh process of the Python runtime with ``-I -S`` (isolated, no ``site``: no
   ``site-packages`` of any environment, no ``PYTHONPATH``, no user folder) runs
   :mod:`orchestrator.stdlib_host` on the FMU: instantiate, initialize, ten steps of the
   default experiment's step size, terminate, free.  Whatever the FMU imports beyond the
   standard library must come from the FMU itself, so the run passes for a portable FMU and,
   for the default build, names the package the target must have (the FMU's stand-in slave
   reports it: see :mod:`orchestrator.fmu_build.embedding`).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["HandoffReport", "check_fmu"]

_HOST = Path(__file__).resolve().parents[1] / "stdlib_host.py"


@dataclass
class HandoffReport:
    """What :func:`check_fmu` found for one FMU.

    Attributes
    ----------
    fmu : Path
    size_bytes : int
    python_version : tuple[int, int] or None
        The Python runtime the FMU was built for (``None``: not one of our FMUs).
    portable : bool
        It carries numpy, numba and llvmlite (``resources/site-packages``).
    recorded_folders : tuple[str, ...]
        Folders of the building machine the FMU may import from (``--build-site-packages``).
    problems : list[str]
        ``fmpy.validate_fmu`` findings and shipped pickles with foreign globals.
    runs_alone : bool
        The isolated run (module docstring, item 3) passed.
    run_log : str
        Its standard error (the FMU's log), for the reasons of a failure.
    platforms : tuple[str, ...]
        The platforms it has binaries for (``binaries/<platform>/``, e.g. ``linux64``).
    """

    fmu: Path
    size_bytes: int
    python_version: tuple[int, int] | None
    portable: bool
    recorded_folders: tuple[str, ...]
    problems: list[str] = field(default_factory=list)
    runs_alone: bool = False
    run_log: str = ""
    platforms: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True if the FMU is valid and runs with the Python runtime alone."""
        return not self.problems and self.runs_alone

    def summary(self) -> str:
        """A few lines for the terminal."""
        version = ("%d.%d" % self.python_version) if self.python_version else "unknown"
        lines = [f"{self.fmu.name}: {self.size_bytes / 1e6:.1f} MB, platform "
                 f"{', '.join(self.platforms) or 'none (no binaries)'}, built for Python {version}, "
                 + ("portable (carries numpy, numba, llvmlite)" if self.portable
                    else "not portable (the target's Python must have numpy; numba for speed)")]
        if self.recorded_folders:
            lines.append("  may import from folders of the building machine: "
                         + ", ".join(self.recorded_folders))
        lines += [f"  invalid: {p}" for p in self.problems]
        if self.runs_alone:
            lines.append("  runs with the Python runtime alone (isolated process, standard library only)")
        else:
            reason = next((ln.strip() for ln in self.run_log.splitlines() if "cannot start" in ln),
                          self.run_log.strip().splitlines()[-1] if self.run_log.strip() else "no output")
            lines.append(f"  does not run with the Python runtime alone: {reason}")
        return "\n".join(lines)


def _boot_facts(z: zipfile.ZipFile) -> tuple[tuple[int, int] | None, tuple[str, ...]]:
    """(build Python version, recorded folders) from the FMU's boot data
    (``resources/fmuboot.json``, :func:`orchestrator.fmu_build.fmu_boot.read_boot_data`); ``(None, ())``
    where it is missing or malformed."""
    from .fmu_boot import DATA_FILE, BootDataError, validate_boot_data

    try:
        data = validate_boot_data(json.loads(z.read(f"resources/{DATA_FILE}").decode("utf-8")), DATA_FILE)
    except (KeyError, ValueError, BootDataError):
        return None, ()
    major, minor = data["build_python"]
    return (int(major), int(minor)), tuple(str(f) for f in data["site_dirs"])


def check_fmu(fmu: Path | str, python: Path | str | None = None, *, timeout: float = 600.0) -> HandoffReport:
    """Check one FMU as the module docstring describes.

    Parameters
    ----------
    fmu : Path or str
        The ``.fmu`` file.
    python : Path or str, optional
        The Python runtime to try it with (default: this interpreter's base executable, i.e.
        the runtime without any virtual environment).
    timeout : float, optional
        Seconds for the isolated run.

    Raises
    ------
    FileNotFoundError
        If ``fmu`` does not exist.
    ValueError
        If it is not an FMU archive.
    """
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from ..archives import check_archive
    from .kernel_pickles import scan_archive

    path = Path(fmu)
    if not path.is_file():
        raise FileNotFoundError(f"no FMU at {path}")
    check_archive(path)          # ArchiveError (a ValueError): nothing extracted
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            version, folders = _boot_facts(z)
    except zipfile.BadZipFile as exc:
        raise ValueError(f"{path} is not an FMU (zip) archive: {exc}") from exc
    report = HandoffReport(fmu=path, size_bytes=path.stat().st_size, python_version=version,
                           portable=any(n.startswith("resources/site-packages/") for n in names),
                           recorded_folders=folders, problems=list(validate_fmu(str(path))),
                           platforms=tuple(sorted({n.split("/")[1] for n in names
                                                   if n.startswith("binaries/") and n.count("/") >= 2
                                                   and not n.endswith("/")})))
    for name, foreign in scan_archive(path).items():
        report.problems.append(f"{name} is a pickle that names {', '.join(foreign)}, outside numba's "
                               "own: loading it would run that code")
    md = read_model_description(str(path))
    if md.coSimulation is None:
        report.problems.append("no co-simulation interface")
        return report
    step = (md.defaultExperiment.stepSize if md.defaultExperiment and md.defaultExperiment.stepSize
            else 1e-3)
    exe = Path(python) if python else Path(getattr(sys, "_base_executable", sys.executable))
    tmp = Path(tempfile.mkdtemp(prefix="maglev_check_"))
    try:
        unzip = tmp / "fmu"
        with zipfile.ZipFile(path) as z:
            z.extractall(unzip)
        plan = tmp / "plan.txt"
        plan.write_text(f"fmu {md.modelName} {unzip} {md.coSimulation.modelIdentifier} {md.guid}\n"
                        f"run 10 {float(step)!r}\n")
        try:
            done = subprocess.run([str(exe), "-I", "-S", str(_HOST), str(plan)], capture_output=True,
                                  text=True, timeout=timeout, check=False, cwd=tmp)
            report.runs_alone = done.returncode == 0
            report.run_log = done.stderr
        except subprocess.TimeoutExpired:
            report.run_log = f"no result after {timeout:g} s"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report
