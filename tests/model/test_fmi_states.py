"""The FMI state machine declared once (models/maglev_fmi/states.py): the native wrapper's
header is the table's, and the C compiler reads the same masks and transitions from it."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from maglev_fmi import states
from orchestrator.fmu_build.native_build import NATIVE_SOURCE_DIR

HEADER = NATIVE_SOURCE_DIR / "fmi_states.h"


def test_the_committed_header_is_generated_from_the_table() -> None:
    assert HEADER.read_text() == states.c_header(), (
        "orchestrator/fmu_build/native/fmi_states.h differs from models/maglev_fmi/states.py: run "
        "python -m maglev_fmi.states > orchestrator/fmu_build/native/fmi_states.h")


def test_the_bridge_declares_no_state_table_of_its_own() -> None:
    bridge = (NATIVE_SOURCE_DIR / "bridge.c").read_text()
    assert '#include "fmi_states.h"' in bridge
    for name in ("ALLOWED[N_STATES] =", "enum {\n    ST_", "STATE_NAMES[2][N_STATES] ="):
        assert name not in bridge


def test_the_table_follows_the_standard() -> None:
    """FMI 2.0 section 4.2.4, figure 6 and table 4.2.4 (co-simulation), spot checks written
    from the standard, not from the table."""
    expect = {
        ("instantiated", "get"): False, ("instantiated", "set"): True, ("instantiated", "do_step"): False,
        ("initialization", "get"): True, ("initialization", "setup"): False,
        ("step", "do_step"): True, ("step", "exit_init"): False, ("step", "status"): True,
        ("step_failed", "do_step"): False, ("step_failed", "terminate"): True, ("step_failed", "set"): False,
        ("terminated", "set"): False, ("terminated", "get"): True, ("terminated", "reset"): True,
        ("error", "get"): True, ("error", "do_step"): False, ("error", "reset"): True,
    }
    for (state, op), ok in expect.items():
        assert states.allowed(state, op) is ok, (state, op)
    assert [states.after(op) for op in ("enter_init", "exit_init", "terminate", "reset", "get")] == [
        "initialization", "step", "terminated", "instantiated", None]
    every = {s.key for s in states.STATES}
    assert all(set(op.allowed_in) <= every for op in states.OPERATIONS)
    assert len({s.c_name for s in states.STATES}) == len(states.STATES)
    with pytest.raises(KeyError):
        states.allowed("step", "no_such_call")


_PRINT_TABLE = r"""
#include <stdio.h>
#include "fmi_states.h"
int main(void) {
    for (int s = 0; s < N_STATES; s++)
        for (int op = 0; op < N_OPERATIONS; op++)
            printf("%s %d %d\n", STATE_NAMES[0][s], op, (ALLOWED[s] & OP(op)) != 0);
    for (int op = 0; op < N_OPERATIONS; op++) printf("after %d %d\n", op, STATE_AFTER[op]);
    return 0;
}
"""


def test_the_compiled_header_holds_the_table(tmp_path: Path) -> None:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "a C compiler is needed (the native wrapper is built with it)"
    shutil.copy(HEADER, tmp_path)
    (tmp_path / "t.c").write_text(_PRINT_TABLE)
    subprocess.run([cc, "-std=c11", "-Wall", "-Werror", "-I.", "-o", "t", "t.c"], cwd=tmp_path, check=True)
    lines = subprocess.run([str(tmp_path / "t")], capture_output=True, text=True, check=True).stdout.split("\n")
    got_allowed = {(s, int(op)): flag == "1" for s, op, flag in
                   (line.split() for line in lines if line and not line.startswith("after"))}
    want = {(s.fmi2, i): states.allowed(s.key, op.key)
            for s in states.STATES for i, op in enumerate(states.OPERATIONS)}
    assert got_allowed == want
    keys = [s.key for s in states.STATES]
    got_after = [int(line.split()[2]) for line in lines if line.startswith("after")]
    assert got_after == [keys.index(op.after) if op.after else -1 for op in states.OPERATIONS]
