"""The FMU's boot module (orchestrator/fmu_build/fmu_boot.py) as a module: importing it boots nothing,
its boot data (resources/fmuboot.json) is written deterministically and read with checks
that name what is wrong."""
from __future__ import annotations

import ast
import inspect
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from orchestrator.fmu_build import embedding, fmu_boot
from orchestrator.fmu_build.embedding import BOOT_MODULE, HostSupport, boot_data, host_files
from orchestrator.fmu_build.fmu_boot import DATA_FILE, BootDataError, read_boot_data, validate_boot_data

_SUPPORT = HostSupport(libpython=None, patchelf=None, site_dirs=("/somewhere/site-packages",),
                       python_version=(3, 11))
_BUNDLE = {"maglev_fmi": "a" * 64, "m": "b" * 64}


def _good() -> dict[str, Any]:
    return json.loads(boot_data("M", "m", "M", _SUPPORT, bundle=_BUNDLE))


def test_importing_the_module_boots_nothing() -> None:
    assert not hasattr(fmu_boot, "FMU_SLAVE_CLASS") and not hasattr(fmu_boot, "M")
    assert Path(fmu_boot.__file__).resolve() == BOOT_MODULE
    assert embedding.source_files is fmu_boot.source_files and embedding.tree_sha256 is fmu_boot.tree_sha256


def test_the_build_copies_the_module_unchanged_and_writes_its_data() -> None:
    files = host_files("M", "m", "M", _SUPPORT, bundle=_BUNDLE)
    boot = files["resources/slavemodule.txt"].decode()
    assert files[f"resources/{boot}.py"] == BOOT_MODULE.read_bytes()
    data = json.loads(files[f"resources/{DATA_FILE}"])
    assert data == {"format": fmu_boot.DATA_FORMAT, "model": "M", "slave_module": "m", "slave_class": "M",
                    "bridge_file": "M.python.so", "build_python": [3, 11], "site_dirs": [],
                    "cache_folder": "maglev_numba_cache", "bundle": dict(sorted(_BUNDLE.items()))}
    recorded = json.loads(boot_data("M", "m", "M", _SUPPORT, build_site_packages=True))
    assert recorded["site_dirs"] == ["/somewhere/site-packages"] and recorded["bundle"] == {}


def test_the_data_is_written_deterministically() -> None:
    raw = boot_data("M", "m", "M", _SUPPORT, bundle=dict(reversed(list(_BUNDLE.items()))))
    assert raw == boot_data("M", "m", "M", _SUPPORT, bundle=_BUNDLE)
    assert raw == (json.dumps(json.loads(raw), sort_keys=True, separators=(",", ":")) + "\n").encode()


def test_a_good_file_is_read(tmp_path: Path) -> None:
    (tmp_path / DATA_FILE).write_bytes(boot_data("M", "m", "M", _SUPPORT, bundle=_BUNDLE))
    assert read_boot_data(str(tmp_path)) == _good()


@pytest.mark.parametrize(("content", "expected"), [
    (None, "cannot be read"),
    (b"{not json", "is not JSON"),
    (b"\xff\xfe", "is not JSON"),
    (b"[1, 2]", "must be a JSON object, not list"),
    ({"drop": "bundle"}, "has no 'bundle'"),
    ({"extra": 1}, "unknown key 'extra'"),
    ({"format": 2}, "'format' of the FMU's boot data must be the number 1"),
    ({"build_python": "3.11"}, "'build_python' of the FMU's boot data must be a list of two integers"),
    ({"build_python": [3, True]}, "'build_python'"),
    ({"site_dirs": ["relative/site-packages"]}, "'site_dirs' of the FMU's boot data must be a list of absolute"),
    ({"slave_class": "not a name"}, "'slave_class' of the FMU's boot data must be a class name"),
    ({"bridge_file": "../evil.so"}, "'bridge_file' of the FMU's boot data must be a file name"),
    ({"cache_folder": ".."}, "'cache_folder'"),
    ({"bundle": {"m": "short"}}, "'bundle' of the FMU's boot data must be an object of module name -> hex SHA-256"),
    ({"bundle": ["m"]}, "'bundle'"),
])
def test_a_malformed_file_gives_a_clear_error(tmp_path: Path, content: Any, expected: str) -> None:
    if isinstance(content, dict):
        data = _good()
        if "drop" in content:
            del data[content["drop"]]
        else:
            data.update(content)
        content = json.dumps(data).encode()
    if content is not None:
        (tmp_path / DATA_FILE).write_bytes(content)
    with pytest.raises(BootDataError) as info:
        read_boot_data(str(tmp_path))
    message = str(info.value)
    assert expected in message and str(tmp_path / DATA_FILE) in message, message


def test_the_build_refuses_to_write_bad_data() -> None:
    with pytest.raises(BootDataError, match="slave_module"):
        boot_data("M", "not-a-module", "M", _SUPPORT)
    with pytest.raises(BootDataError, match="the FMU's boot data must be a JSON object"):
        validate_boot_data("text", "here")


def test_an_fmu_with_malformed_data_stops_with_the_message(tmp_path: Path) -> None:
    """The copy in an FMU's resources/ boots on import and reports a malformed data file."""
    files = host_files("M", "m", "M", _SUPPORT)
    boot = files["resources/slavemodule.txt"].decode()
    (tmp_path / f"{boot}.py").write_bytes(files[f"resources/{boot}.py"])
    (tmp_path / DATA_FILE).write_text('{"format": 1}')
    done = subprocess.run([sys.executable, "-I", "-c", f"import sys; sys.path.insert(0, {str(tmp_path)!r}); "
                           f"import {boot}"], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode != 0
    assert "BootDataError" in done.stderr and "the FMU's boot data has no 'model'" in done.stderr, done.stderr


def _body_without_docstring(func: Any) -> str:
    node = ast.parse(inspect.getsource(func)).body[0]
    assert isinstance(node, ast.FunctionDef)
    body = node.body[1:] if isinstance(node.body[0], ast.Expr) else node.body
    return "\n".join(ast.dump(n) for n in body if not isinstance(n, ast.Import))   # os: local or global


def test_the_folder_rule_is_the_kernel_cache_s() -> None:
    """The boot module keeps its own copy of maglev_shaft._jit.unsafe_folder (it runs before any
    bundled package may be imported): the same code."""
    from maglev_shaft._jit import unsafe_folder

    assert _body_without_docstring(fmu_boot.unsafe_folder) == _body_without_docstring(unsafe_folder)
    assert fmu_boot.unsafe_folder("/nonexistent/folder") == unsafe_folder("/nonexistent/folder")


_FIND_CLASS = """
import importlib, sys
sys.path.insert(0, sys.argv[1])
module = importlib.import_module(sys.argv[2])
with open(module.__file__) as f:
    code = compile(f.read(), sys.argv[2], "exec")
scope = {}
exec(code, vars(module), scope)       # what PythonFMU 0.7's findClass does
from pythonfmu import Fmi2Slave
found = sorted(k for k, v in scope.items() if isinstance(v, type) and issubclass(v, Fmi2Slave))
print(found, module.FMU_SLAVE_CLASS.__name__, getattr(module, found[0]) is module.FMU_SLAVE_CLASS)
"""


@pytest.mark.parametrize("importable", [True, False])
def test_pythonfmus_class_search_finds_the_slave(tmp_path: Path, importable: bool) -> None:
    """PythonFMU's binary executes the entry module again with a fresh dict of locals and takes
    the slave class from the names bound there: the real class, or the stand-in."""
    if importable:
        (tmp_path / "m.py").write_text("from pythonfmu import Fmi2Slave\n\n\nclass M(Fmi2Slave):\n    pass\n")
    files = host_files("M", "m", "M", HostSupport(libpython=None, patchelf=None, site_dirs=(),
                                                  python_version=(sys.version_info[0], sys.version_info[1])))
    for name, data in files.items():
        (tmp_path / name.removeprefix("resources/")).write_bytes(data)
    boot = files["resources/slavemodule.txt"].decode()
    done = subprocess.run([sys.executable, "-c", _FIND_CLASS, str(tmp_path), boot],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["['M']", "M", "True"], done.stdout


_FIND_CLASS_AFTER_ANOTHER_COPY = """
import importlib, shutil, sys
first, second, name = sys.argv[1:4]
sys.path.insert(0, first)
module = importlib.import_module(name)          # the first copy of the FMU boots ...
shutil.rmtree(first)                            # ... and its folder goes (simulate_fmu)
sys.path.insert(0, second)                      # PythonFMU's ctor, for the second copy
module = importlib.import_module(name)          # cached: the first copy's namespace
with open(second + "/" + name + ".py") as f:
    code = compile(f.read(), name, "exec")      # findClass compiles under the module's name
scope = {}
exec(code, vars(module), scope)
from pythonfmu import Fmi2Slave
found = sorted(k for k, v in scope.items() if isinstance(v, type) and issubclass(v, Fmi2Slave))
cls = getattr(module, found[0])
print(found, cls is module.FMU_SLAVE_CLASS, sys.path[0] == second, repr((cls.__doc__ or "")[:300]))
"""


@pytest.mark.parametrize("second_data", ["good", "malformed"])
def test_pythonfmus_class_search_in_a_second_copy_whose_first_is_gone(tmp_path: Path, second_data: str) -> None:
    """Two copies of one FMU share the entry module's name (two extractions; an FMU and its FMI
    3.0 twin).  PythonFMU's class search for the second runs in the first's namespace, whose
    folder may be deleted: it boots from the second copy's folder, and a failure there gives
    the stand-in slave (an exception would crash PythonFMU's binary)."""
    files = host_files("M", "m", "M", HostSupport(libpython=None, patchelf=None, site_dirs=(),
                                                  python_version=(sys.version_info[0], sys.version_info[1])))
    folders = [tmp_path / "first", tmp_path / "second"]
    for folder in folders:
        folder.mkdir()
        (folder / "m.py").write_text("from pythonfmu import Fmi2Slave\n\n\nclass M(Fmi2Slave):\n    pass\n")
        for name, data in files.items():
            (folder / name.removeprefix("resources/")).write_bytes(data)
    if second_data == "malformed":
        (folders[1] / DATA_FILE).write_text('{"format": 1}')
    boot = files["resources/slavemodule.txt"].decode()
    done = subprocess.run([sys.executable, "-c", _FIND_CLASS_AFTER_ANOTHER_COPY, *map(str, folders), boot],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    found, same, second_first, doc = done.stdout.strip().split(" ", 3)
    assert (found, same, second_first) == ("['M']", "True", "True"), done.stdout
    if second_data == "good":
        assert "'M'" not in doc and "boot data" not in doc, doc      # the real class (no docstring)
    else:
        assert "the FMU's boot data has no 'model'" in doc and str(folders[1]) in doc, doc
