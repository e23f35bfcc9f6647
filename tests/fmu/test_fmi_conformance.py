"""FMI 2.0 conformance of the built FMUs as other masters read the standard.

* outputs are valid in Initialization Mode (between ``fmi2EnterInitializationMode`` and
  ``fmi2ExitInitializationMode``) and equal those after it;
* ``needsExecutionTool`` is false;
* after initialization a ``fixed`` parameter cannot be set (the call changes nothing), a
  ``tunable`` one takes effect at the next step; constants and outputs are never set;
* unknown value references and wrong types are errors, not crashes;
* an oversize communication step is refused at once;
* the FMI state machine (section 4.2.4) refuses calls out of order.

Two error paths are tested (see :mod:`maglev_fmi`): the built FMUs through FMPy with
PythonFMU's binary (refusals logged with status error, the call returns, nothing changes, the
instance keeps working and is freed normally), and the slave classes in process with
``fmi_error_status=True``, the way the project's native FMI wrapper constructs them (refusals
raise exceptions that the wrapper maps to ``fmi2Error``).
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Callable

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmu_helpers import FmuInstance

from maglev_control.shaft_controller_current import ShaftControllerCurrent
from maglev_control.shaft_controller_voltage import ShaftControllerVoltage
from maglev_fmi import (
    FmiCallError,
    FmiStateError,
    InitializationError,
    ModelSlave,
    StepSizeError,
    VariableAccessError,
    VariableTypeError,
)
from maglev_plant.shaft_plant_current import ShaftPlantCurrent
from maglev_plant.shaft_plant_voltage import ShaftPlantVoltage
from maglev_shaft import COILS

MODELS = ("ShaftPlantCurrent", "ShaftPlantVoltage", "ShaftControllerCurrent", "ShaftControllerVoltage")
CLASSES: dict[str, type[ModelSlave]] = {
    "ShaftPlantCurrent": ShaftPlantCurrent, "ShaftPlantVoltage": ShaftPlantVoltage,
    "ShaftControllerCurrent": ShaftControllerCurrent, "ShaftControllerVoltage": ShaftControllerVoltage}
TA = 1.0e-3
ERROR = 3                                           # fmi2Error, the status of a logged refusal
TRAJECTORY = json.dumps({"Y": {"initial": -1e-4}, "Z": {"initial": 5e-5}, "theta": {"initial": 1e-4}})

#: non-default parameters (Real/Integer), inputs and strings set in Initialization Mode
SETUP: dict[str, dict[str, dict[str, Any]]] = {
    "ShaftPlantCurrent": {
        "params": {"m": 6.3, "Y_0": -1e-4, "Z_0": 4e-5, "theta_0": 2e-4, "omega_0": 150.0,
                   "X_0": 2e-5, "Y_dot_0": 1e-3},
        "inputs": {"i_vy_p": 1.4, "i_hy_p": 1.2, "i_x_p": 0.3},
        "changed": {"Y_0": -5e-5}},
    "ShaftPlantVoltage": {
        "params": {"Y_0": -1e-4, "theta_0": 2e-4, "omega_0": 150.0, "Psi_vy_p_0": 0.02,
                   "Psi_hz_n_0": 0.01},
        "inputs": {"u_vy_p": 2.0, "u_x_n": 1.0},
        "changed": {"Psi_vy_p_0": 0.03}},
    "ShaftControllerCurrent": {
        "params": {"s0": 400.0, "m": 6.2, "i_max": 7.0},
        "inputs": {"Y_mv": -1e-4, "Y_mh": -1e-4},
        "strings": {"trajectory": TRAJECTORY},
        "changed": {"m": 6.6}},
    "ShaftControllerVoltage": {
        "params": {"s0": 400.0, "m": 6.2, "bias_current": 1.2},
        "inputs": {"Y_mv": -1e-4, "Y_mh": -1e-4, "i_vy_p": 1.0},
        "strings": {"trajectory": TRAJECTORY},
        "changed": {"bias_current": 1.4}},
}


def outputs(inst: FmuInstance) -> list[str]:
    return [v.name for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]


def errors(inst: FmuInstance, *others: FmuInstance) -> list[str]:
    """Error messages of ``inst``.  PythonFMU's binary passes every message to the logger of
    the instance instantiated last, so with ``others`` alive they are looked for there too (by
    the instance name the slaves put in each message)."""
    return [text for i in (inst, *others) for status, text in i.messages
            if status >= ERROR and (not others or f"'{inst.fmu.instanceName}'" in text)]


BINARIES = ("default", "pythonfmu")


@pytest.fixture(scope="module")
def pythonfmu_fmu_paths(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The current plant and controller with PythonFMU's own binary (``MAGLEV_NATIVE_WRAPPER=0``),
    as built where no C compiler exists."""
    from orchestrator.fmu_build.build import build_fmus

    out = tmp_path_factory.mktemp("fmu_pythonfmu")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MAGLEV_NATIVE_WRAPPER", "0")
        paths = build_fmus(out, ["ShaftPlantCurrent", "ShaftControllerCurrent"])
    assert not any(carries_native_wrapper(p) for p in paths)
    return {p.stem: p for p in paths}


@pytest.fixture(params=BINARIES)
def binary(request: pytest.FixtureRequest) -> str:
    """``default``: the FMUs as built here (our native wrapper where a compiler exists);
    ``pythonfmu``: PythonFMU's binary, the fallback."""
    return str(request.param)


@pytest.fixture
def binary_paths(binary: str, fmu_paths: dict[str, Path], request: pytest.FixtureRequest) -> dict[str, Path]:
    return fmu_paths if binary == "default" else request.getfixturevalue("pythonfmu_fmu_paths")


def carries_native_wrapper(path: Path) -> bool:
    """True if the FMU runs in the project's own FMI wrapper (orchestrator.fmu_build.native_build)."""
    with zipfile.ZipFile(path) as z:
        return any(n.startswith("binaries/linux64/") and n.endswith(".python.so") for n in z.namelist())


def instance(path: Path, name: str, parameters: dict[str, Any] | None = None,
             initialize: bool = True) -> FmuInstance:
    """:class:`FmuInstance` that remembers its FMU's path."""
    return FmuInstance(path, name, parameters, initialize=initialize)


def refused(inst: FmuInstance, others: list[FmuInstance], call: Any, *args: Any) -> str:
    """Make an FMI call that the FMU must refuse; return the error it logged.

    Native wrapper: the call returns fmi2Error.  PythonFMU's binary: fmi2OK (fmi2Discard for
    fmi2DoStep), since that binary turns any other report into fmi2Fatal; the refusal is in
    the log only.
    """
    before = len(errors(inst, *others))
    if carries_native_wrapper(inst.path):  # type: ignore[attr-defined]
        with pytest.raises(FMICallException) as exc:
            call(*args)
        assert exc.value.status == ERROR
    elif call.__name__ == "doStep":
        with pytest.raises(FMICallException) as exc:
            call(*args)
        assert exc.value.status == 2
    else:
        call(*args)
    new = errors(inst, *others)[before:]
    assert new, "no error logged"
    return "\n".join(new)


def close(inst: FmuInstance) -> None:
    """Terminate (where the state allows it) and free."""
    if inst._freed:
        return
    inst._freed = True
    try:
        inst.fmu.terminate()
    except FMICallException:                       # e.g. the native wrapper's Error state
        pass
    inst.fmu.freeInstance()


def slave(model: str, **kwargs: Any) -> ModelSlave:
    """An in-process slave, constructed the way the native FMI wrapper does."""
    s = CLASSES[model](instance_name="inproc", resources="/tmp", visible=False, **kwargs)
    s.setup_experiment(0.0, None, None)
    return s


def vrs(s: ModelSlave, *names: str) -> list[int]:
    by_name = {v.name: vr for vr, v in s.vars.items()}
    return [by_name[n] for n in names]


def initialized(model: str, **kwargs: Any) -> ModelSlave:
    s = slave(model, **kwargs)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


# ---------------------------------------------------------------------- item 1
@pytest.mark.parametrize("model", MODELS)
def test_outputs_in_initialization_mode_equal_those_after_exit(fmu_paths: dict[str, Path], model: str) -> None:
    """Outputs read in Initialization Mode follow from the parameters and inputs set so far
    (also after a parameter changed there) and equal those after fmi2ExitInitializationMode."""
    setup = SETUP[model]
    inst = instance(fmu_paths[model], "initmode", setup["params"], initialize=False)
    try:
        for name, value in setup.get("strings", {}).items():
            inst.fmu.setString([inst.vr[name]], [value])
        inst.set(setup["inputs"])
        names = outputs(inst)
        first = inst.get(names)
        inst.set(setup["changed"])                      # the model is built again
        during = inst.get(names)
        assert during != first
        inst.exit_initialization()
        after = inst.get(names)
        assert during == after
        assert not errors(inst), errors(inst)
        by = dict(zip(names, during, strict=True))
        if model.startswith("ShaftPlant"):
            assert by["Y_mv"] != 0.0 and by["omega"] == 150.0
        elif model == "ShaftControllerCurrent":
            assert by["i_vy_p"] > 0.5 and by["Y_ref"] == -1e-4
        else:
            assert by["u_vy_p"] != 0.0 and by["i_wanted_vy_p"] > 0.5 and by["Y_ref"] == -1e-4
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_reading_outputs_in_initialization_mode_changes_no_result(fmu_paths: dict[str, Path], model: str) -> None:
    """Ten steps after an early read equal ten steps without one (exit's build is authoritative)."""
    setup = SETUP[model]
    runs = []
    for early in (False, True):
        inst = instance(fmu_paths[model], f"early{early}", setup["params"], initialize=False)
        try:
            for name, value in setup.get("strings", {}).items():
                inst.fmu.setString([inst.vr[name]], [value])
            if early:
                inst.get(outputs(inst))
            inst.set(setup["inputs"])
            if early:
                inst.get(outputs(inst))
            inst.exit_initialization()
            rows = []
            for _ in range(10):
                inst.step(TA)
                rows.append(inst.get(outputs(inst)))
            runs.append(rows)
        finally:
            inst.free()
    assert runs[0] == runs[1]


def test_outputs_in_initialization_mode_with_a_bad_parameter() -> None:
    """A model that cannot be built yet: an error, not stale zeros without a word."""
    s = slave("ShaftPlantCurrent", fmi_error_status=True)
    s.enter_initialization_mode()
    s.set_real(vrs(s, "m"), [-1.0])
    with pytest.raises(InitializationError, match=r"\bm\b"):
        s.get_real(vrs(s, "Y_mv"))
    s.set_real(vrs(s, "m"), [6.0])
    assert s.get_real(vrs(s, "Y_mv")) == [0.0]
    fallback = slave("ShaftPlantCurrent")
    fallback.enter_initialization_mode()
    fallback.set_real(vrs(fallback, "m"), [-1.0])
    assert fallback.get_real(vrs(fallback, "Y_mv")) == [0.0]        # the start value, and:
    assert any(m.status == ERROR and "Initialization Mode" in m.msg for m in fallback.log_queue)


# ---------------------------------------------------------------------- item 2
@pytest.mark.parametrize("model", MODELS)
def test_needs_execution_tool_is_false(fmu_paths: dict[str, Path], model: str) -> None:
    path = fmu_paths[model]
    cs = read_model_description(str(path)).coSimulation
    assert cs is not None and cs.needsExecutionTool is False
    with zipfile.ZipFile(path) as z:
        cosim = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation")
    assert cosim is not None and cosim.get("needsExecutionTool") == "false"


# ---------------------------------------------------------------------- item 6 (a)
def test_after_initialization_fixed_parameter_refused(binary_paths: dict[str, Path], binary: str) -> None:
    """Plant: ``m = 60`` after initialization is refused and changes nothing (getReal; through
    PythonFMU's binary, which lets the instance go on, also the motion against a twin)."""
    path = binary_paths["ShaftPlantCurrent"]
    twin = instance(path, "twin")
    touched = instance(path, "touched")
    try:
        for inst in (touched, twin):
            inst.set({"i_vy_p": 1.5, "i_hy_p": 1.3})
            inst.step(TA)
        message = refused(touched, [twin], touched.fmu.setReal, [touched.vr["m"]], [60.0])
        assert "m (parameter, fixed) cannot be set after fmi2ExitInitializationMode" in message
        assert touched.get(["m"]) == [6.0]
        refused(touched, [twin], touched.fmu.setInteger, [touched.vr["noise_seed"]], [7])
        assert touched.fmu.getInteger([touched.vr["noise_seed"]]) == [0]
        if not carries_native_wrapper(path):
            for _ in range(5):
                for inst in (touched, twin):
                    inst.step(TA)
            names = outputs(touched)
            assert touched.get(names) == twin.get(names)          # the model still has m = 6
    finally:
        close(touched)
        close(twin)


def test_after_initialization_tunable_parameters_take_effect(binary_paths: dict[str, Path]) -> None:
    """``sensor_dropout`` (plant), ``levitation`` and ``discretization`` (controller) are taken
    after initialization and act from the next step on (they were already; kept as a guard)."""
    with instance(binary_paths["ShaftPlantCurrent"], "dropout") as plant:
        plant.step(TA)
        plant.fmu.setInteger([plant.vr["sensor_dropout"]], [2])
        assert math.isfinite(plant.get(["Y_mv"])[0])              # ... from the next step on
        plant.step(TA)
        assert math.isnan(plant.get(["Y_mv"])[0]) and math.isfinite(plant.get(["Y_mh"])[0])
        assert not errors(plant)
    with instance(binary_paths["ShaftControllerCurrent"], "ctl") as ctl:
        ctl.set({"Y_mv": -1e-4, "Y_mh": -1e-4})
        ctl.step(TA)
        ctl.fmu.setInteger([ctl.vr["discretization"]], [1])
        ctl.fmu.setBoolean([ctl.vr["levitation"]], [False])
        ctl.step(TA)                                 # sample at t_1 with levitation off ...
        ctl.step(TA)                                 # ... shown from t_2 on
        assert ctl.get([f"i_{c}" for c in COILS]) == [0.0] * len(COILS)
        assert ctl.fmu.getInteger([ctl.vr["discretization"]]) == [1]
        assert not errors(ctl)


@pytest.mark.parametrize("setter, name, value, getter, unchanged", [
    ("setReal", "Ta", 2e-3, "getReal", 1e-3),
    ("setInteger", "n_sub", 3, "getInteger", 11),
    ("setBoolean", "beta_feedback", False, "getBoolean", True),
    ("setString", "trajectory", '{"Y": {"initial": 1e-4}}', "getString", b"{}"),
])
def test_controller_fixed_parameter_of_each_type_refused(binary_paths: dict[str, Path], binary: str,
                                                         setter: str, name: str, value: Any,
                                                         getter: str, unchanged: Any) -> None:
    inst = instance(binary_paths["ShaftControllerCurrent"], "ctl")
    try:
        inst.step(TA)
        message = refused(inst, [], getattr(inst.fmu, setter), [inst.vr[name]], [value])
        assert f"{name} (parameter, fixed)" in message
        assert getattr(inst.fmu, getter)([inst.vr[name]]) == [unchanged]
    finally:
        close(inst)


def test_state_rules_of_setting_variables_in_process() -> None:
    """FMI 2.0 section 4.2.4 with ``fmi_error_status=True``: what may be set in which state."""
    s = slave("ShaftPlantCurrent", fmi_error_status=True)
    m, y0, inp, out, td = vrs(s, "m", "Y_0", "i_vy_p", "Y_mv", "sensor_dropout")
    (sha,) = vrs(s, "model_sha256")
    s.set_real([m, inp], [6.0, 0.5])                              # instantiated: parameters, inputs
    with pytest.raises(VariableAccessError, match="constant"):
        s.set_string([sha], ["x"])
    with pytest.raises(VariableAccessError, match="computed by the model"):
        s.set_real([out], [1.0])
    s.enter_initialization_mode()
    s.set_real([y0], [-1e-4])
    with pytest.raises(VariableAccessError):
        s.set_real([y0, out], [-2e-4, 1.0])                       # all or nothing
    assert s.get_real([y0]) == [-1e-4]
    s.exit_initialization_mode()
    with pytest.raises(VariableAccessError, match=r"m \(parameter, fixed\) cannot be set after"):
        s.set_real([inp, m], [0.7, 60.0])
    assert s.get_real([inp, m]) == [0.5, 6.0]
    assert isinstance(s, ShaftPlantCurrent) and s.sim is not None and s.sim.model.params.m == 6.0
    s.set_real([inp], [0.7])                                      # inputs and tunables: fine
    s.set_integer([td], [1])
    assert s.do_step(0.0, TA)
    s.terminate()
    calls: list[tuple[Callable[..., Any], tuple[Any, ...]]] = [(s.set_real, ([inp], [0.0])),
                                                                 (s.set_integer, ([td], [0]))]
    for call, args in calls:
        with pytest.raises(VariableAccessError, match="after fmi2Terminate"):
            call(*args)
    assert s.get_real([inp]) == [0.7]


_PYTHON_STATES = ("instantiated", "initialization", "step", "terminated")


def _slave_in(model: str, state: str) -> ModelSlave:
    s = CLASSES[model](instance_name="inproc", resources="/tmp", visible=False, fmi_error_status=True)
    if state == "instantiated":
        return s
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    if state != "initialization":
        s.exit_initialization_mode()
    if state == "terminated":
        s.terminate()
    assert s._state == state
    return s


@pytest.mark.parametrize("model", ["ShaftPlantCurrent", "ShaftControllerCurrent"])
@pytest.mark.parametrize("state", _PYTHON_STATES)
def test_the_python_slave_follows_the_declared_state_table(model: str, state: str) -> None:
    """The Python path (PythonFMU's binary, in-process) refuses exactly the calls that
    maglev_fmi.states (and so the native wrapper's fmi_states.h) does not allow, with
    FmiStateError for a call of the wrong state, and goes to the declared next state."""
    from maglev_fmi import states

    input_name = "i_vy_p" if "Plant" in model else "Y_mv"
    calls: dict[str, Callable[[ModelSlave], Any]] = {
        "setup": lambda s: s.setup_experiment(0.0, None, None),
        "enter_init": lambda s: s.enter_initialization_mode(),
        "exit_init": lambda s: s.exit_initialization_mode(),
        "do_step": lambda s: s.do_step(0.0, TA),
        "terminate": lambda s: s.terminate(),
        "get": lambda s: s.get_real(vrs(s, input_name)),
        "set": lambda s: s.set_real(vrs(s, input_name), [0.0]),
    }
    for op, call in calls.items():
        s = _slave_in(model, state)
        if states.allowed(state, op):
            call(s)
            assert s._state == (states.after(op) or state), op
        else:
            with pytest.raises((FmiStateError, VariableAccessError)) as info:
                call(s)
            assert states.state(state).when in str(info.value), (op, str(info.value))
            assert s._state == state, op


# ---------------------------------------------------------------------- item 6 (b)
#: (function, variable or value reference, value to set or None, what PythonFMU's binary returns)
_BAD_ACCESS = [
    ("getReal", 123456, None, [math.nan]),
    ("getReal", "noise_seed", None, [math.nan]),
    ("getInteger", "m", None, [0]),
    ("getBoolean", "m", None, [False]),
    ("getString", "noise_seed", None, [b""]),
    ("setReal", "noise_seed", 3.0, None),
    ("setBoolean", 10**6, True, None),
    ("setInteger", "Y_mv", 1, None),
]


@pytest.mark.parametrize("function, ref, value, placeholder", _BAD_ACCESS)
def test_unknown_value_reference_and_wrong_type_through_fmpy(binary_paths: dict[str, Path], binary: str,
                                                             function: str, ref: Any, value: Any,
                                                             placeholder: Any) -> None:
    """An error (native wrapper: fmi2Error; PythonFMU's binary: logged, a placeholder returned),
    never fmi2Fatal; nothing changes and the instance is freed normally."""
    inst = instance(binary_paths["ShaftPlantCurrent"], "vr")
    try:
        inst.step(TA)
        vr = inst.vr[ref] if isinstance(ref, str) else ref
        args = ([vr],) if value is None else ([vr], [value])
        before = inst.get(outputs(inst) + ["m"])
        message = refused(inst, [], getattr(inst.fmu, function), *args)
        assert (f"unknown value reference {vr}" in message if isinstance(ref, int)
                else f"({ref}) is an" in message or f"({ref}) is a " in message), message
        if not carries_native_wrapper(inst.path) and placeholder is not None:
            got = getattr(inst.fmu, function)(*args)
            assert [g if g == g else "nan" for g in got] == [p if p == p else "nan" for p in placeholder]
        assert inst.get(outputs(inst) + ["m"]) == before
        assert inst.fmu.getInteger([inst.vr["noise_seed"]]) == [0]
        if not carries_native_wrapper(inst.path):
            inst.step(TA)                            # PythonFMU's binary: the instance goes on
    finally:
        close(inst)


@pytest.mark.parametrize("model", MODELS)
def test_unknown_value_reference_and_wrong_type_raise_in_process(model: str) -> None:
    s = initialized(model, fmi_error_status=True)
    real = vrs(s, "m")[0]
    integer = next(vr for vr, v in s.vars.items() if type(v).__name__ == "Integer")
    string = vrs(s, "model_sha256")[0]
    cases: tuple[tuple[Callable[..., Any], tuple[Any, ...], type[Exception]], ...] = (
            (s.get_real, ([real, len(s.vars)],), VariableAccessError),
            (s.get_real, ([-1],), VariableAccessError),
            (s.set_real, ([len(s.vars) + 5], [1.0]), VariableAccessError),
            (s.get_integer, ([real],), VariableTypeError),
            (s.get_real, ([integer],), VariableTypeError),
            (s.set_integer, ([real], [1]), VariableTypeError),
            (s.get_boolean, ([string],), VariableTypeError),
            (s.set_string, ([real], ["1"]), VariableTypeError),
            (s.get_string, ([real],), VariableTypeError))
    for call, args, error in cases:
        with pytest.raises(error) as exc:
            call(*args)
        assert isinstance(exc.value, ValueError) and isinstance(exc.value, FmiCallError)
        assert "\n" not in str(exc.value) and str(s.modelName) in str(exc.value)
    assert s.get_real([real]) == [6.0]


# ---------------------------------------------------------------------- item 6 (c)
def test_oversize_step_refused_through_fmpy(binary_paths: dict[str, Path], binary: str) -> None:
    """The plant refuses steps above 100 h_max (0.1 s by default) at once and keeps its state;
    the controller any step above Ta.  Native wrapper: fmi2Error; PythonFMU's binary: fmi2Discard."""
    path = binary_paths["ShaftPlantCurrent"]
    for h in (0.2, 1e6):                             # 0.2 s first: on a plant without bound it ends
        plant = instance(path, "big")
        try:
            plant.step(TA)
            before = plant.get(outputs(plant))
            message = refused(plant, [], plant.fmu.doStep, plant.time, h)
            assert "bound" in message and "h_max" in message
            assert plant.get(outputs(plant)) == before
        finally:
            close(plant)
    with instance(path, "bound") as plant:
        plant.step(0.1)                              # the bound itself is allowed
    ctl = instance(binary_paths["ShaftControllerCurrent"], "big")
    try:
        assert "Ta" in refused(ctl, [], ctl.fmu.doStep, 0.0, 1e6)
    finally:
        close(ctl)


@pytest.mark.parametrize("model", MODELS)
def test_oversize_step_raises_in_process(model: str) -> None:
    s = initialized(model, fmi_error_status=True)
    for h in (0.2 if model.startswith("ShaftPlant") else 2 * TA, 1e6, 0.0, -TA, math.inf, math.nan):
        with pytest.raises(StepSizeError):
            s.do_step(0.0, h)
    assert s.do_step(0.0, TA)
    big = initialized(model, fmi_error_status=True)
    bound = 100 * 1e-3 if model.startswith("ShaftPlant") else TA
    assert big.do_step(0.0, bound)


# ---------------------------------------------------------------------- item 6 (d): state machine
def test_state_machine_in_process_with_error_status() -> None:
    s = slave("ShaftControllerCurrent", fmi_error_status=True)
    with pytest.raises(FmiStateError, match="fmi2DoStep before fmi2EnterInitializationMode"):
        s.do_step(0.0, TA)
    with pytest.raises(FmiStateError):
        s.exit_initialization_mode()
    with pytest.raises(FmiStateError):
        s.terminate()
    s.enter_initialization_mode()
    with pytest.raises(FmiStateError):
        s.enter_initialization_mode()
    with pytest.raises(FmiStateError, match="in Initialization Mode"):
        s.do_step(0.0, TA)
    s.exit_initialization_mode()
    with pytest.raises(FmiStateError):
        s.exit_initialization_mode()
    assert s.do_step(0.0, TA)
    s.terminate()
    with pytest.raises(FmiStateError, match="fmi2Terminate after fmi2Terminate"):
        s.terminate()
    with pytest.raises(FmiStateError, match="fmi2DoStep after fmi2Terminate"):
        s.do_step(TA, TA)


def test_failed_initialization_with_error_status_raises_one_line() -> None:
    s = slave("ShaftControllerCurrent", fmi_error_status=True)
    s.enter_initialization_mode()
    s.set_string(vrs(s, "trajectory"), ['{"Y": {"movs": []}}'])
    with pytest.raises(InitializationError, match="initialization failed") as exc:
        s.exit_initialization_mode()
    assert "\n" not in str(exc.value) and "movs" in str(exc.value)
    with pytest.raises(FmiStateError, match="initialization failed"):
        s.do_step(0.0, TA)
    # a failure of the model in a step is fmi2Discard (False), not an error
    p = initialized("ShaftPlantCurrent", fmi_error_status=True)
    p.set_real(vrs(p, "i_vy_p"), [math.nan])
    assert p.do_step(0.0, TA) is False
    assert any(m.status == ERROR and "non-finite" in m.msg for m in p.log_queue)


def test_without_error_status_refusals_are_logged_not_raised() -> None:
    """PythonFMU's binary maps an exception to fmi2Fatal: nothing may raise there."""
    s = slave("ShaftPlantCurrent")
    assert s.fmi_error_status is False
    assert s.do_step(0.0, TA) is False
    s.exit_initialization_mode()
    s.enter_initialization_mode()
    s.set_real(vrs(s, "m"), [-1.0])
    s.exit_initialization_mode()                          # failed: logged
    assert s.do_step(0.0, TA) is False
    ok = initialized("ShaftPlantCurrent")
    ok.set_real(vrs(ok, "m"), [60.0])
    assert ok.get_real(vrs(ok, "m")) == [6.0]
    assert math.isnan(ok.get_real([10**6])[0])
    assert ok.do_step(0.0, 1e6) is False
    ok.terminate()
    ok.terminate()
    assert ok.do_step(0.0, TA) is False
    for inst, n in ((s, 3), (ok, 5)):
        msgs = [m for m in inst.log_queue if m.status == ERROR]
        assert len(msgs) >= n, [m.msg for m in inst.log_queue]


def test_fmu_state_restores_the_fmi_state_in_process() -> None:
    """fmi2SetFMUstate of a state taken in step mode, after fmi2Terminate: stepping again."""
    s = initialized("ShaftPlantCurrent", fmi_error_status=True)
    assert s.do_step(0.0, TA)
    saved = s._get_fmu_state()
    s.terminate()
    with pytest.raises(FmiStateError):
        s.do_step(TA, TA)
    s._set_fmu_state(saved)
    assert s.do_step(TA, TA)
    s.set_real(vrs(s, "i_vy_p"), [1.0])                  # step-mode rules again
    with pytest.raises(VariableAccessError):
        s.set_real(vrs(s, "m"), [7.0])


_TWO_EXTRACTIONS = """
import shutil, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
outputs = []
for copy in range(2):
    folder = extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, instanceName="copy%d" % copy,
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-4)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs.append(fmu.getReal([vr["Y"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(folder)              # as simulate_fmu does, before the next copy
print(outputs[0] == outputs[1], outputs[0] != 0.0, flush=True)
import os
os._exit(0)     # see the test's docstring
"""


def test_pythonfmus_binary_runs_a_second_extraction_after_the_first_is_gone(
        binary_paths: dict[str, Path]) -> None:
    """Two extractions of one FMU share its entry module's name in one process; the second is
    instantiated after the first's folder was deleted (``simulate_fmu`` one after another).
    PythonFMU's binary executes the entry module again in the first's namespace: it must boot
    from the second's folder (this crashed the host when the boot read the first's folder).

    The script ends with ``os._exit``: with PythonFMU's binary the interpreter's exit aborted
    once ("free(): corrupted unsorted chunks", after both instances had run and were freed) in
    221 runs of this script here (0 in 90 runs of the build before the boot module became a
    file); that exit is not what this test is about.
    """
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _TWO_EXTRACTIONS, str(binary_paths["ShaftPlantCurrent"])],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["True", "True"], done.stdout
