"""Bundle provenance: the SHA-256 of every Python module an FMU bundles (docs/design.md section 10).

Standard library only.
"""
from __future__ import annotations

__all__ = ["BUNDLE_FILE", "read_bundle", "bundle_listing", "parse_bundle_listing"]


#: The file in ``resources/`` where the build records the SHA-256 of every Python module the FMU
#: bundles (``{name: sha256}``, see :func:`orchestrator.fmu_build.embedding.tree_sha256`), reported as
#: ``bundle_sha256``.  The FMU's boot module compares the same hashes (from its boot data,
#: ``resources/fmuboot.json``) with what the process has already imported under those names.
BUNDLE_FILE = "bundle.json"


def read_bundle(resources: str | None) -> dict[str, str]:
    """``{module name: sha256}`` of the modules bundled in the FMU whose ``resources/`` folder
    is ``resources`` (:data:`BUNDLE_FILE`); ``{}`` without a folder or a readable record.

    The FMU's boot module (:mod:`orchestrator.fmu_build.fmu_boot`) checks the same hashes, which the
    build also writes into its boot data (``resources/fmuboot.json``).
    """
    import json
    import os

    if not resources:
        return {}
    try:
        with open(os.path.join(resources, BUNDLE_FILE), encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def bundle_listing(bundle: dict[str, str]) -> str:
    """The value of the String constant ``bundle_sha256``: ``name=sha256`` per bundled module,
    sorted by name, joined by ``;`` (inverse: :func:`parse_bundle_listing`)."""
    return ";".join(f"{name}={sha}" for name, sha in sorted(bundle.items()))


def parse_bundle_listing(text: str) -> dict[str, str]:
    """``{name: sha256}`` from a ``bundle_sha256`` value (:func:`bundle_listing`); items
    without ``=`` are ignored."""
    return {name: sha for name, _, sha in (item.partition("=") for item in text.split(";")) if name and sha}
