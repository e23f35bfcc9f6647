"""Build every FMU of the project from one checkout (``orchestrate build``).

Each FMU is built with PythonFMU from its slave script, with the packages it needs bundled
under ``resources/`` (the shaft model :mod:`maglev_shaft` and the adapter :mod:`maglev_fmi`
in every one).  The build then post-processes ``modelDescription.xml``:

* adds ``<UnitDefinitions>`` and a ``unit`` on every Real variable (PythonFMU writes none);
* turns the variables declared as ``Enumeration`` (held as Integers, PythonFMU has no
  Enumeration) into ``<Enumeration declaredType=...>`` with their ``<TypeDefinitions>``;
* sets ``needsExecutionTool="false"`` (PythonFMU writes ``true``; see :func:`_units_and_xml`);
* declares the ``dependencies`` of every output in ``<ModelStructure>`` and lists the outputs
  as ``<InitialUnknowns>`` (:func:`_declare_dependencies`; PythonFMU writes neither);
* replaces PythonFMU's random GUID by one derived from the FMU's content and drops the
  generation time, and writes the archive with sorted entries and fixed time stamps,

so that building twice from the same sources in the same environment gives byte-identical FMUs
(the voltage controller's compiled kernels hold the path of numba's installation in error
messages of numba's own array code, so two environments at different paths give different
bytes there; the numbers are the same).  Every FMU also ships
the compiled kernels of its packages (numba's cache for a portable CPU target, built once per
content by :mod:`orchestrator.fmu_build.jitcache`), so that it starts without compiling.  Before that,
:func:`orchestrator.fmu_build.embedding.prepare_for_hosts` makes each FMU loadable in hosts that are not
Python processes (a ``libpython`` entry in the Linux binary, an entry module in ``resources/``).
"""
from __future__ import annotations

import hashlib
import importlib.util
import io
import logging
import os
import shutil
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence
from xml.dom import minidom
from xml.etree import ElementTree as ET

from .embedding import RUNTIME_PACKAGES, bundle_hashes, host_files, prepare_for_hosts

if TYPE_CHECKING:
    from maglev_fmi import VariableDecl

__all__ = ["FmuSpec", "FMU_SPECS", "BuildError", "build_fmus", "build_fmu", "default_build_dir",
           "portable_entries", "stale_fmus"]

log = logging.getLogger(__name__)

_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_GUID_NAMESPACE = uuid.UUID("7a1d3c52-5b0e-4f7e-9d62-1c0f1f3a9e11")
_BASE_UNIT_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: the FMU's GUID, one line: fmi2Instantiate of the native wrapper checks fmuGUID against it
#: (orchestrator/fmu_build/native/bridge.c, docs/native_wrapper.md)
GUID_FILE = "resources/guid.txt"


class BuildError(RuntimeError):
    """An FMU could not be built."""


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its model name, slave script (module in a package) and bundled packages."""

    model_name: str
    package: str
    script: str
    bundled: tuple[str, ...]


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("ShaftPlantCurrent", "maglev_plant", "shaft_plant_current.py",
            ("maglev_shaft", "maglev_fmi", "maglev_plant")),
    FmuSpec("ShaftPlantVoltage", "maglev_plant", "shaft_plant_voltage.py",
            ("maglev_shaft", "maglev_fmi", "maglev_plant")),
    FmuSpec("ShaftControllerCurrent", "maglev_control", "shaft_controller_current.py",
            ("maglev_shaft", "maglev_fmi", "maglev_control")),
    FmuSpec("ShaftControllerVoltage", "maglev_control", "shaft_controller_voltage.py",
            ("maglev_shaft", "maglev_fmi", "maglev_control")),
    FmuSpec("ShaftControllerPID", "maglev_control", "shaft_controller_pid.py",
            ("maglev_shaft", "maglev_fmi", "maglev_control")),
)


def checkout_root() -> Path | None:
    """The project checkout this package runs from (editable install or ``PYTHONPATH``), else None.

    A checkout is the package's parent folder when it holds this project's ``pyproject.toml``
    and a ``.git`` (a folder, or a file in a git worktree); an installed copy in site-packages
    has neither next to it.
    """
    root = Path(__file__).resolve().parents[2]
    try:
        pyproject = (root / "pyproject.toml").read_text(encoding="utf-8")
    except OSError:
        return None
    return root if (root / ".git").exists() and 'name = "maglev-shaft-fmi"' in pyproject else None


def default_build_dir() -> Path:
    """The default FMU folder, whatever the current directory: ``<checkout>/build/fmu`` (ignored
    by git) when running from a checkout (:func:`checkout_root`), else the user cache
    ``$XDG_CACHE_HOME/maglev-shaft-fmi/fmu/<version>`` (``~/.cache/...`` by default), one set per
    installed version."""
    root = checkout_root()
    if root is not None:
        return root / "build" / "fmu"
    from ..version import project_version

    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "maglev-shaft-fmi" / "fmu" / project_version()


def default_fmi3_build_dir() -> Path:
    """The folder of the FMI 3.0 variants: ``fmu3`` next to :func:`orchestrator.fmu_build.build.default_build_dir`
    (``<checkout>/build/fmu3``, or ``.../maglev-shaft-fmi/fmu3/<version>`` in the user cache)."""
    fmi2 = default_build_dir()
    return fmi2.parent / "fmu3" if fmi2.name == "fmu" else fmi2.parent.parent / "fmu3" / fmi2.name


def _package_dir(name: str) -> Path:
    module = __import__(name)
    return Path(module.__file__).resolve().parent


def slave_class(spec: FmuSpec) -> Any:
    """The slave class of ``spec`` (imported from this environment's packages)."""
    module = __import__(f"{spec.package}.{Path(spec.script).stem}", fromlist=["_"])
    return getattr(module, spec.model_name)


def _bundled_modules(spec: FmuSpec) -> tuple[str, ...]:
    """The top-level Python modules the FMU bundles: its packages and its slave script."""
    return spec.bundled + (Path(spec.script).stem,)


def _units_and_xml(spec: FmuSpec, xml_bytes: bytes, content_digest: str,
                   bundle: Mapping[str, str] | None = None) -> bytes:
    """Add units and unit definitions, set a content-derived GUID, drop the time stamp,
    declare ``needsExecutionTool="false"`` and write the start value of ``bundle_sha256``
    (:func:`maglev_fmi.bundle_listing` of ``bundle``; the slave reads the same from
    ``resources/bundle.json`` at run time).

    ``needsExecutionTool`` (FMI 2.0, section 4.3.1, and ``fmi2ModelDescription.xsd``): "If
    true, a tool is needed to execute the model and the FMU just contains the communication to
    this tool" -- tool coupling, where the FMU's binary talks to a separate simulator that must
    be installed and running.  PythonFMU writes ``true`` by default.  Our FMUs need a Python
    runtime and the packages they import, but that is a runtime library the FMU's binary loads
    into the host's own process (like any shared library an FMU depends on), not a separate
    tool: the model itself is in the FMU (``resources/``), nothing runs outside the host process
    and nothing must be started first.  The same holds for the hand-off build (``--portable``)
    that carries its own dependencies.  So the flag is ``false`` (PyFMI refuses to load FMUs
    that declare ``true``).
    """
    from maglev_fmi import UNIT_DEFINITIONS, bundle_listing

    slave = slave_class(spec)(instance_name="build")
    units = {name: info.unit for name, info in slave.variable_decls.items()}
    enumerations = {name: info.enumeration for name, info in slave.variable_decls.items()
                    if info.enumeration is not None}
    root = ET.fromstring(xml_bytes)
    root.attrib.pop("generationDateAndTime", None)
    cosim = root.find("CoSimulation")
    if cosim is None:
        raise BuildError(f"{spec.model_name}: modelDescription.xml has no CoSimulation element")
    cosim.set("needsExecutionTool", "false")
    root.set("guid", "{" + str(uuid.uuid5(_GUID_NAMESPACE, spec.model_name + content_digest)) + "}")
    used: list[str] = []
    types: dict[str, tuple[tuple[str, str], ...]] = {}
    for sv in root.iter("ScalarVariable"):
        name = sv.get("name", "")
        unit = units.get(name)
        _write_range(sv, slave.variable_decls.get(name))
        if name == "bundle_sha256" and bundle and sv.find("String") is not None:
            sv.find("String").set("start", bundle_listing(dict(bundle)))  # type: ignore[union-attr]
        if name in enumerations:          # PythonFMU wrote an Integer: make it the Enumeration
            type_name, items = enumerations[name]
            if types.setdefault(type_name, items) != items:
                raise BuildError(f"{spec.model_name}: enumeration type {type_name} declared twice "
                                 "with different items")
            integer = sv.find("Integer")
            if integer is None:
                raise BuildError(f"{spec.model_name}: enumeration {name} was not written as an Integer")
            integer.tag = "Enumeration"
            integer.set("declaredType", type_name)
            continue
        real = sv.find("Real")
        if real is None:
            continue
        if unit is None:
            raise BuildError(f"{spec.model_name}: Real variable {name} has no unit")
        real.set("unit", unit)
        if unit not in used:
            used.append(unit)
    unit_defs = ET.Element("UnitDefinitions")
    for unit in sorted(used):
        u = ET.SubElement(unit_defs, "Unit", name=unit)
        exps = UNIT_DEFINITIONS[unit]
        attrs = {k: str(int(exps[k])) for k in _BASE_UNIT_ORDER if k in exps}
        if "factor" in exps:
            attrs["factor"] = repr(float(exps["factor"]))
        if attrs:
            ET.SubElement(u, "BaseUnit", attrs)
    children = list(root)
    idx = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(idx, unit_defs)
    if types:                             # after UnitDefinitions (fmi2ModelDescription.xsd order)
        type_defs = ET.Element("TypeDefinitions")
        for type_name, items in sorted(types.items()):
            simple = ET.SubElement(type_defs, "SimpleType", name=type_name)
            enum = ET.SubElement(simple, "Enumeration")
            for value, (item, description) in enumerate(items):
                ET.SubElement(enum, "Item", name=item, value=str(value), description=description)
        root.insert(idx + 1, type_defs)
    _declare_dependencies(root, slave.initialization_dependencies())
    _annotate(root, slave.interface_annotation())
    pretty = minidom.parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    # minidom leaves blank lines from the original pretty print; drop them
    return b"\n".join(line for line in pretty.splitlines() if line.strip()) + b"\n"


def _annotate(root: ET.Element, attributes: Mapping[str, str]) -> None:
    """Write what the master checks of the FMU (:meth:`maglev_fmi.ModelSlave.interface_annotation`)
    as ``<VendorAnnotations><Tool name="maglev-shaft-fmi"><Interface .../></Tool>``, before
    ``<ModelVariables>`` (fmi2ModelDescription.xsd order; a Tool holds one element)."""
    from ..version import ANNOTATION_ELEMENT, ANNOTATION_TOOL

    if not attributes:
        return
    annotations = ET.Element("VendorAnnotations")
    tool = ET.SubElement(annotations, "Tool", name=ANNOTATION_TOOL)
    ET.SubElement(tool, ANNOTATION_ELEMENT, dict(attributes))
    idx = next(i for i, c in enumerate(root) if c.tag == "ModelVariables")
    root.insert(idx, annotations)


def _declare_dependencies(root: ET.Element, initial: Mapping[str, Sequence[str]]) -> None:
    """``<ModelStructure>`` with the ``dependencies`` of every output (FMI 2.0 section 2.2.8).

    Without ``dependencies`` an importer must assume that every output depends on every input
    at the same communication point, and a plant-controller loop becomes an algebraic loop
    (OMSimulator iterated it at every step).  None of our outputs does (docs/design.md
    section 8, *Dependencies*): an FMU's outputs change only in ``fmi2DoStep`` (the plant's
    from its state at the end of the step, the controller's from the sample taken at the
    step's start, so at ``t_{k+1}`` it shows ``U_{k+1}`` computed from ``y(t_k)``), never when an
    input is set.  So every ``<Outputs>`` entry has ``dependencies=""``.

    Initialization Mode differs: the outputs are computed by the model from the parameters
    (and, where ``initial`` says so, from the inputs set so far), so they are ``initial=
    "calculated"`` (the FMI default for outputs; no ``start``) and listed in
    ``<InitialUnknowns>``, whose knowns are the inputs and the variables with
    ``initial="exact"``.  Each one depends on every parameter (a conservative, true
    statement) and on the inputs ``initial[name]`` (the slave's
    ``initialization_dependencies()``): the current plant's ``P_loss`` on its coil currents;
    the controller's outputs on none, since its first sample of the measurements is taken in
    the first ``fmi2DoStep`` and ``U_0`` comes from the reference alone.
    """
    svs = list(root.iter("ScalarVariable"))
    index = {sv.get("name", ""): i + 1 for i, sv in enumerate(svs)}
    outputs = [sv for sv in svs if sv.get("causality") == "output"]
    parameters = [index[sv.get("name", "")] for sv in svs if sv.get("causality") == "parameter"]
    for sv in outputs:
        sv.attrib.pop("initial", None)                  # "calculated", the default for outputs
        for typ in sv:
            typ.attrib.pop("start", None)
    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for child in list(structure):
        if child.tag in ("Outputs", "InitialUnknowns"):
            structure.remove(child)
    if not outputs:
        return
    out_el = ET.Element("Outputs")
    init_el = ET.Element("InitialUnknowns")
    for sv in outputs:
        name = sv.get("name", "")
        ET.SubElement(out_el, "Unknown", index=str(index[name]), dependencies="")
        deps = sorted(parameters + [index[n] for n in initial.get(name, ())])
        ET.SubElement(init_el, "Unknown", index=str(index[name]), dependencies=" ".join(map(str, deps)))
    structure.insert(0, out_el)
    structure.append(init_el)           # after Outputs and Derivatives (fmi2ModelDescription.xsd)


def _write_range(sv: ET.Element, info: VariableDecl | None) -> None:
    """``min``/``max`` of a variable's type element from its declared range
    (:class:`maglev_fmi.VariableDecl`; the FMU refuses values outside it)."""
    element = next(iter(sv), None)
    if info is None or element is None or element.tag not in ("Real", "Integer"):
        return
    for attr, value in (("min", info.minimum), ("max", info.maximum)):
        if value is not None:
            element.set(attr, repr(float(value)) if element.tag == "Real" else str(int(value)))


def _rewrite(spec: FmuSpec, raw: Path, dest: Path, *, portable: bool = False,
             build_site_packages: bool = False, extra: Mapping[str, bytes] | None = None,
             fmi3: bool = False) -> None:
    with zipfile.ZipFile(raw) as zin:
        # only the platform built and tested for: PythonFMU ships a win64 binary too, which
        # neither our wrapper nor a portable FMU's Linux wheels would run with
        entries = {i.filename: zin.read(i) for i in zin.infolist() if not i.is_dir()
                   and (not i.filename.startswith("binaries/") or i.filename.startswith("binaries/linux64/"))}
    # fingerprints of the bundled modules, checked by the entry module in the host process
    bundle = bundle_hashes(entries, _bundled_modules(spec))
    # loadable outside Python too: libpython entry, entry module (orchestrator.fmu_build.embedding)
    entries = prepare_for_hosts(entries, spec.model_name, Path(spec.script).stem, spec.model_name,
                                build_site_packages=build_site_packages, bundle=bundle)
    if portable:
        entries.update(portable_entries())
    entries.update(extra or {})          # the compiled kernels (orchestrator.fmu_build.jitcache)
    md = entries.pop("modelDescription.xml")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode())
        digest.update(entries[name])
    digest.update(md.split(b"guid=")[0])
    entries["modelDescription.xml"] = _units_and_xml(spec, md, digest.hexdigest(), bundle)
    # the GUID where the native wrapper finds it in any host (FMPy extracts no modelDescription.xml)
    entries[GUID_FILE] = (ET.fromstring(entries["modelDescription.xml"]).get("guid", "") + "\n").encode()
    if fmi3:                             # the FMI 3.0 variant of this FMU (orchestrator.fmu_build.fmi3_build)
        from .fmi3_build import fmi3_entries

        entries = fmi3_entries(spec.model_name, entries)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, entries[name])
    dest.write_bytes(buf.getvalue())


def portable_entries(packages: Sequence[str] = RUNTIME_PACKAGES) -> dict[str, bytes]:
    """``resources/site-packages/...`` entries with the run-time packages of the building environment.

    A portable FMU (``orchestrate build --portable``) carries numpy, numba and llvmlite (with
    the shared libraries their wheels ship, e.g. ``numpy.libs``) so that its only requirement
    at the target is the Python runtime it was built for.  Test suites and the building
    environment's caches are left out.  Every module gets a hash-checked bytecode file
    (PEP 552, :func:`_hash_pyc`): an FMU is extracted to a fresh folder at every start, where
    time-stamped bytecode would never be current, and compiling numba's and numpy's sources
    again took about 0.8 s of each cold start.  The boot module puts the folder before the
    interpreter's own packages; a package the host process has already imported is used as
    it is.

    Raises
    ------
    BuildError
        If a package is not installed in the building environment.
    """
    out: dict[str, bytes] = {}
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise BuildError(f"--portable: package {name} is not installed in this environment")
        pkg_dir = Path(next(iter(spec.submodule_search_locations))).resolve()
        site = pkg_dir.parent
        folders = [pkg_dir] + [d for d in (site / f"{name}.libs", site / f"{name}_libs") if d.is_dir()]
        for folder in folders:
            for path in sorted(folder.rglob("*")):
                rel = path.relative_to(site)
                if (not path.is_file() or path.is_symlink() or path.suffix == ".pyc"
                        or any(part in ("__pycache__", "tests") for part in rel.parts)):
                    continue
                arc = f"resources/site-packages/{rel.as_posix()}"
                data = out[arc] = path.read_bytes()
                if path.suffix == ".py":
                    pyc = _hash_pyc(data, arc)
                    if pyc is not None:
                        cached = Path(importlib.util.cache_from_source(arc))
                        out[cached.as_posix()] = pyc
    return out


def _hash_pyc(source: bytes, name: str) -> bytes | None:
    """Bytecode of ``source`` as a checked-hash ``.pyc`` (valid wherever the file is extracted);
    ``None`` for a file this interpreter cannot compile (left to the target)."""
    # CPython's own helper of py_compile's checked-hash mode; private, so not in typeshed
    from importlib._bootstrap_external import _code_to_hash_pyc  # pyright: ignore[reportAttributeAccessIssue]

    try:
        code = compile(source, name, "exec", dont_inherit=True)
    except (SyntaxError, ValueError):
        return None
    return bytes(_code_to_hash_pyc(code, importlib.util.source_hash(source), checked=True))


def build_fmu(spec: FmuSpec, out_dir: Path, *, portable: bool = False,
              build_site_packages: bool = False, kernel_cache: Path | None = None,
              fmi3: bool = False) -> Path:
    """Build one FMU into ``out_dir``; returns the path of ``<model_name>.fmu``.

    Parameters
    ----------
    spec : FmuSpec
    out_dir : Path
    portable : bool, optional
        Bundle the run-time packages (:func:`portable_entries`): the FMU then needs only the
        Python runtime it was built for at the target.
    build_site_packages : bool, optional
        Let the FMU import from the building environment's ``site-packages`` where they are
        safe (see :func:`orchestrator.fmu_build.embedding.boot_data`; off by default).
    kernel_cache : Path, optional
        numba's cache of the kernels (:func:`orchestrator.fmu_build.jitcache.kernel_cache`): the files
        of the bundled packages' modules go to ``resources/maglev_numba_cache/``.
    fmi3 : bool, optional
        Build the FMU's FMI 3.0 co-simulation variant instead (:mod:`orchestrator.fmu_build.fmi3_build`).

    Raises
    ------
    BuildError
        If PythonFMU fails or the result lacks units.
    """
    from pythonfmu.builder import FmuBuilder

    out_dir.mkdir(parents=True, exist_ok=True)
    script = _package_dir(spec.package) / spec.script
    if not script.is_file():
        raise BuildError(f"slave script {script} not found")
    project_files = [_package_dir(p) for p in spec.bundled]
    with tempfile.TemporaryDirectory(prefix="maglev_build_") as tmp:
        staging = Path(tmp) / "src"
        staging.mkdir()
        # copy sources without caches so the FMU content depends on the sources only
        copies = []
        for pkg in project_files:
            dst = staging / pkg.name
            shutil.copytree(pkg, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            copies.append(dst)
        staged_script = staging / spec.script
        shutil.copy2(script, staged_script)
        saved_path = list(sys.path)
        try:
            raw = FmuBuilder.build_FMU(staged_script, dest=Path(tmp) / "raw", project_files=copies,
                                       canGetAndSetFMUstate=True)
        except Exception as exc:
            raise BuildError(f"PythonFMU failed to build {spec.model_name}: {exc}") from exc
        finally:
            sys.path[:] = saved_path
            sys.modules.pop(Path(spec.script).stem, None)
        dest = out_dir / f"{spec.model_name}.fmu"
        from .jitcache import entries_for

        try:
            _rewrite(spec, Path(raw), dest, portable=portable, build_site_packages=build_site_packages,
                     extra=entries_for(kernel_cache, spec.bundled, spec.model_name), fmi3=fmi3)
        except (RuntimeError, ValueError) as exc:
            if not fmi3:
                raise
            raise BuildError(f"{spec.model_name}: no FMI 3.0 variant: {exc}") from exc
    log.info("built %s", dest)
    return dest


def build_fmus(out_dir: Path | None = None, names: Sequence[str] | None = None, *,
               portable: bool = False, build_site_packages: bool = False,
               fmi3: bool = False) -> list[Path]:
    """Build the FMUs named (all by default) into ``out_dir`` (default :func:`default_build_dir`,
    with ``fmi3`` :func:`default_fmi3_build_dir`).

    ``portable``, ``build_site_packages`` and ``fmi3``: see :func:`build_fmu`.  The FMUs are built into a
    staging folder next to ``out_dir`` and put into place only when all are built
    (:func:`_put_in_place`).

    Raises
    ------
    BuildError
        For an unknown name or a failed build.
    """
    if out_dir is None and fmi3:
        out_dir = default_fmi3_build_dir()
    out_dir = Path(out_dir) if out_dir is not None else default_build_dir()
    specs: Iterable[FmuSpec] = FMU_SPECS
    if names:
        known = {s.model_name: s for s in FMU_SPECS}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise BuildError(f"unknown FMU(s) {', '.join(unknown)}; known: {', '.join(known)}")
        specs = [known[n] for n in names]
    from .jitcache import kernel_cache

    # numba's cache of every kernel signature, compiled once for a portable CPU target, shipped
    # only as verified (orchestrator.fmu_build.jitcache.verify)
    cache = kernel_cache([_package_dir(p) for p in sorted({p for s in FMU_SPECS for p in s.bundled})],
                         _build_without_kernels)
    from ..progress import ProgressBar

    specs = list(specs)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.building-", dir=out_dir.parent))
    # a portable FMU bundles numpy, numba and llvmlite: tens of seconds each
    bar = ProgressBar(len(specs), "FMU", ("build (portable)" if portable else "build") + (" FMI 3.0" if fmi3 else ""),
                      heartbeat=15.0 if portable else None)
    built = []
    try:
        for s in specs:
            built.append(build_fmu(s, stage, portable=portable, build_site_packages=build_site_packages,
                                   kernel_cache=cache, fmi3=fmi3))
            bar.update(1)
        _put_in_place(stage, out_dir)
    finally:
        bar.close()
        shutil.rmtree(stage, ignore_errors=True)
    return [out_dir / p.name for p in built]


def _put_in_place(stage: Path, out_dir: Path) -> None:
    """Move the FMUs built into ``stage`` (a folder next to ``out_dir``) into ``out_dir``.

    A folder holding only FMUs (the default build folder) is replaced as a whole, as a run's
    result folder is (:func:`orchestrator.results.swap_into_place`; the FMUs not rebuilt are
    linked into the stage first), so that a killed build leaves the old set intact and a
    finished one the new set, never a mix.  Into a folder with other files (``--out .``) the
    FMUs are moved one by one (``os.replace``, each atomic), after every one was built.
    """
    from ..results import swap_into_place

    if not out_dir.exists():
        swap_into_place(stage, out_dir)
        return
    entries = list(out_dir.iterdir())
    if out_dir.is_symlink() or any(not (p.is_file() and p.suffix == ".fmu") or p.is_symlink() for p in entries):
        for fmu in sorted(stage.glob("*.fmu")):
            os.replace(fmu, out_dir / fmu.name)
        return
    for old in entries:
        if not (stage / old.name).exists():
            try:
                os.link(old, stage / old.name)
            except OSError:
                shutil.copy2(old, stage / old.name)
    swap_into_place(stage, out_dir)


def _build_without_kernels(out_dir: Path) -> None:
    """Every FMU without compiled kernels into ``out_dir``: what the kernel cache is compiled
    from (:func:`orchestrator.fmu_build.jitcache.kernel_cache`)."""
    for spec in FMU_SPECS:
        build_fmu(spec, out_dir, kernel_cache=None)


def _is_current(spec: FmuSpec, path: Path) -> bool:
    """True if the FMU at ``path`` bundles exactly the sources of this checkout."""
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            expected: dict[str, Path] = {f"resources/{spec.script}": _package_dir(spec.package) / spec.script}
            for pkg in spec.bundled:
                for f in _package_dir(pkg).glob("*.py"):
                    expected[f"resources/{pkg}/{f.name}"] = f
            bundled = {n for n in names if n.startswith("resources/maglev_") and n.endswith(".py")}
            if bundled != {n for n in expected if n.startswith("resources/maglev_")}:
                return False
            if not all(arc in names and z.read(arc) == src.read_bytes() for arc, src in expected.items()):
                return False
            sources = {arc: src.read_bytes() for arc, src in expected.items()}
            host = host_files(spec.model_name, Path(spec.script).stem, spec.model_name,
                              bundle=bundle_hashes(sources, _bundled_modules(spec)))
            if not all(arc in names and z.read(arc) == data for arc, data in host.items()):
                return False
            # parts an older build lacks: our native wrapper (where this machine can compile
            # it), the shipped kernels (where numba is installed), the flag of the XML
            from maglev_shaft._jit import JIT_ENABLED

            from .native_build import bridge_file_name, find_compiler

            if find_compiler() is not None and os.environ.get("MAGLEV_NATIVE_WRAPPER", "1") != "0" \
                    and f"binaries/linux64/{bridge_file_name(spec.model_name)}" not in names:
                return False
            if JIT_ENABLED and not any(n.endswith(".nbc") for n in names):
                return False
            return b'needsExecutionTool="false"' in z.read("modelDescription.xml")
    except (OSError, zipfile.BadZipFile, KeyError):
        return False


def stale_fmus(out_dir: Path | None = None, names: Sequence[str] | None = None) -> list[str]:
    """Model names of the project's FMUs that are missing in ``out_dir`` or were built from
    other sources than this checkout's."""
    out_dir = Path(out_dir) if out_dir is not None else default_build_dir()
    wanted = [s for s in FMU_SPECS if not names or s.model_name in names]
    return [s.model_name for s in wanted if not _is_current(s, out_dir / f"{s.model_name}.fmu")]
