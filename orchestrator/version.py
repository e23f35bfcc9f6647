"""The version of this project and the git commit it runs from (``orchestrate --version``)."""
from __future__ import annotations

import functools
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["DISTRIBUTION", "project_version", "git_revision", "version_text"]

#: Name of the distribution (``pip``/``importlib.metadata``) of this project.
DISTRIBUTION = "maglev-shaft-fmi"
#: the tool name of the annotation in which an FMU declares what the master checks (the
#: project's name): FMI 2.0 ``<VendorAnnotations><Tool name="maglev-shaft-fmi"><Interface .../>
#: </Tool>``, FMI 3.0 ``<Annotations><Annotation type="maglev-shaft-fmi"><Interface .../>
#: </Annotation>``.  The build writes the attributes of ``<Interface>`` from
#: ``maglev_fmi.ModelSlave.interface_annotation``; ``orchestrator.fmu_interface`` reads them.
ANNOTATION_TOOL = DISTRIBUTION
#: the element inside the annotation
ANNOTATION_ELEMENT = "Interface"


def project_version() -> str:
    """The installed version of :data:`DISTRIBUTION` (``"unknown"`` if not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown"


@functools.lru_cache(maxsize=1)
def git_revision() -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` if this package runs from a git checkout, else None.

    The package counts as running from a checkout only if git tracks its own
    ``__init__.py`` (a copy installed into a virtual environment inside some repository
    does not).  ``dirty``: tracked files differ from the commit.  Never raises: without git,
    or on any git failure, the answer is None.
    """
    pkg = Path(__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(pkg), *args], capture_output=True, text=True,
                                  timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout if done.returncode == 0 else None

    if git("ls-files", "--error-unmatch", "--", "__init__.py") is None:
        return None
    commit = git("rev-parse", "HEAD")
    if commit is None:
        return None
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}


def version_text() -> str:
    """One line for ``orchestrate --version``: version, and the git commit if any."""
    text = f"orchestrate ({DISTRIBUTION}) {project_version()}"
    rev = git_revision()
    if rev is not None:
        text += f", git {rev['commit'][:12]}{' with local changes' if rev['dirty'] else ''}"
    return text
