"""The PythonFMU work-arounds of :mod:`orchestrator.pythonfmu_quirks`, one test per symptom."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from orchestrator import pythonfmu_quirks
from orchestrator.errors import FmuCallError
from orchestrator.fmu_interface import FmuInterface
from orchestrator.pythonfmu_quirks import (
    add_slave_module_reference,
    keep_after_fatal,
    logged_initialization_error,
    remove_resources_from_sys_path,
    share_installed_packages,
)


def _iface(tool: str) -> FmuInterface:
    return FmuInterface(path=Path("x.fmu"), fmi_version="2.0", model_name="M", model_identifier="M",
                        guid="{0}", generation_tool=tool, variables={})


def _slave_folder(tmp_path: Path, name: str) -> Path:
    """An extracted FMU whose PythonFMU slave module is ``name``."""
    resources = tmp_path / "unzip" / "resources"
    resources.mkdir(parents=True)
    (resources / "slavemodule.txt").write_text(f"{name}\n")
    (resources / f"{name}.py").write_text("VALUE = 42\n")
    return tmp_path / "unzip"


def test_slave_module_gets_the_reference_pythonfmu_takes_away(tmp_path: Path) -> None:
    """PythonFMU 0.7 drops one reference to the slave module's dict per instantiation: the
    work-around adds one per instance (else the second instance finds a freed module)."""
    name = "quirk_slave_refcount"
    unzip = _slave_folder(tmp_path, name)
    try:
        add_slave_module_reference(unzip, _iface("PythonFMU 0.7.0"))
        module = sys.modules[name]
        before = sys.getrefcount(vars(module))
        add_slave_module_reference(unzip, _iface("PythonFMU 0.7.0"))
        after = sys.getrefcount(vars(module))
        assert after == before + 1
        assert str(unzip / "resources") not in sys.path     # imported, path restored
    finally:
        sys.modules.pop(name, None)


def test_other_fmus_are_left_alone(tmp_path: Path) -> None:
    name = "quirk_slave_other_tool"
    unzip = _slave_folder(tmp_path, name)
    add_slave_module_reference(unzip, _iface("Dymola"))
    assert name not in sys.modules
    assert not keep_after_fatal(_iface("Dymola"), True, object())


def test_two_instances_of_one_fmu_in_one_process_both_run(fmu_dir: Path) -> None:
    """The symptom itself: a second run (a new instance of the same PythonFMU) in this process."""
    from orchestrator.master import run_scenario
    from orchestrator.scenario import load_scenario

    scenario = load_scenario("fig2-mean", fmu_dir, {"scenario.stop_time": "0.005"})
    first, second = run_scenario(scenario), run_scenario(scenario)
    assert first.completed and second.completed
    for column, values in first.data.items():
        assert (values == second.data[column]).all(), column


def test_a_fatal_pythonfmu_instance_is_kept_not_freed() -> None:
    """Freeing a PythonFMU 0.7 instance after fmi2Fatal corrupts the interpreter: it is kept."""
    fmu = object()
    assert not keep_after_fatal(_iface("PythonFMU 0.7.0"), False, fmu)
    assert all(fmu not in kept for kept in pythonfmu_quirks.LEAKED)
    assert keep_after_fatal(_iface("PythonFMU 0.7.0"), True, fmu)
    assert any(fmu in kept for kept in pythonfmu_quirks.LEAKED)


def test_an_error_logged_in_exit_initialization_fails_the_run() -> None:
    """A slave that logs an error in fmi2ExitInitializationMode (it cannot return one) fails."""
    assert logged_initialization_error("instance plant (P)", "plant", None) is None
    error = logged_initialization_error("instance plant (P)", "plant", "bad Ta\nTraceback ...")
    assert isinstance(error, FmuCallError)
    assert error.function == "fmi2ExitInitializationMode" and error.instance == "plant"
    assert str(error).endswith("logged an error: bad Ta")
    assert error.fmu_message == "bad Ta\nTraceback ..."


def test_deleted_resources_folders_leave_sys_path(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    keep = str(tmp_path / "elsewhere")
    monkeypatch.setattr(sys, "path", [keep, str(tmp_path / "a" / "resources"), str(tmp_path / "b" / "resources")])
    remove_resources_from_sys_path([tmp_path / "a", tmp_path / "b"])
    assert sys.path == [keep]


@pytest.mark.parametrize("identical", [True, False])
def test_bundled_package_is_imported_from_the_installation_only_when_identical(tmp_path: Path, monkeypatch,
                                                                               identical: bool) -> None:
    """Bundled packages equal to installed ones are imported from the installation, so that
    modules do not point at a run's deleted folder; a differing one is left to the FMU."""
    name = f"maglev_sharetest_{'same' if identical else 'diff'}"
    site, resources = tmp_path / "site", tmp_path / "resources"
    for root, text in ((site, "X = 1\n"), (resources, "X = 1\n" if identical else "X = 2\n")):
        (root / name).mkdir(parents=True)
        (root / name / "__init__.py").write_text(text)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.delitem(sys.modules, name, raising=False)
    try:
        share_installed_packages(resources)
        if identical:
            assert Path(str(sys.modules[name].__file__)).parent == site / name
        else:
            assert name not in sys.modules
    finally:
        sys.modules.pop(name, None)
