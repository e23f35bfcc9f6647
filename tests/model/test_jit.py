"""maglev_shaft._jit: every compiled function has one form, run compiled and as Python
(``MAGLEV_JIT=0``, as without numba): the same closed loops agree."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from kernel_loops import _LOOPS, FIG2, ROOT, current_loop, run_loops

from maglev_control import MEAN_VALUE, QUASI_CONTINUOUS

_UNCOMPILED = """
import json, sys
sys.path.insert(0, "tests/model")
from maglev_shaft._jit import JIT_ENABLED
import kernel_loops as t
print(json.dumps({"jit": JIT_ENABLED, "loops": t.run_loops()}))
"""


@pytest.mark.slow
def test_compiled_and_uncompiled_runs_agree() -> None:
    """``MAGLEV_JIT=0`` runs every function as plain Python: the same closed loops (all branches
    of both samples, contact in the plant) give the compiled numbers."""
    env = dict(os.environ, MAGLEV_JIT="0")
    proc = subprocess.run([sys.executable, "-c", _UNCOMPILED], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["jit"] is False
    for (kind, *_), a, b in zip(_LOOPS, res["loops"], run_loops(), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        assert np.abs(b[:, 1]).max() > 2e-5 or np.abs(b[:, 0]).max() > 2e-5      # the shaft moved
        # per column: numba's libm and Python's differ in the last bit; signals below 1e-12 of
        # the loop's scale are rounding noise on both
        scale = np.abs(b).max(axis=0)
        live = scale > 1e-12 * scale.max()
        assert np.max(np.abs(a - b)[:, live] / scale[live]) < 1e-9, kind
    first = np.asarray(res["loops"][0])
    assert first[:, -1].max() == 1.0 and first[-1, -2] == 1.0   # touchdown; the failed sample counted


@pytest.mark.slow      # compiles the plant and the controller kernels on a cold cache (about 30 s)
@pytest.mark.parametrize("disc", [MEAN_VALUE, QUASI_CONTINUOUS])
def test_closed_loop_through_every_branch_tracks(disc: int) -> None:
    rows = current_loop(FIG2, disc, steps=40)
    Y = rows[:, 1]
    assert abs(Y[11] - 1e-4) < 1.5e-5 and abs(Y[-1] - (-1e-4)) < 1.5e-5    # both transitions done
