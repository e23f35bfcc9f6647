"""A scenario's reference trajectories against its plants' backup-bearing clearances.

The controller refuses a trajectory that closes an air gap of its model
(:func:`maglev_control.builder.check_air_gaps`); it does not know the backup bearings, whose
clearance (0.25 mm radial, 0.30 mm axial by default) is a parameter of the plant.  A scenario
knows both, so before the first step the run (:func:`orchestrator.paper.analysis.run_into`, the
points of ``orchestrate sweep``) has the master (``checks``, :data:`orchestrator.master.PreRunCheck`:
a pre-run hook that this layer installs; the master itself knows nothing of the shaft) ask
:func:`clearance_warnings` whether a
controller's trajectory leaves the clearance of a plant, evaluated at the bearing planes
(eq. (3): ``X``, ``(y_v, z_v)``, ``(y_h, z_h)``) by the plant's own contact test
(:func:`maglev_shaft.contact.contact_margins`, per sample).  That is a warning, not an error: a
touchdown may be what the scenario is about (then it says ``[metrics] expect = "touchdown"``
and is not warned); the run's status reports the touchdown either way.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["clearance_warnings"]

_PLANT = ("clearance_radial", "clearance_axial", "l_fv", "l_fh")
_MARGINS = ("the axial clearance", "the radial clearance at bearing v",
            "the radial clearance at bearing h")


def _value(spec: Any, iface: Any, name: str) -> Any:
    if name in spec.parameters:
        return spec.parameters[name]
    return iface.variables[name].start


def clearance_warnings(scenario: Any, interfaces: Mapping[str, Any]) -> list[str]:
    """One line per (controller, plant) pair whose trajectory leaves the plant's clearance.

    Parameters
    ----------
    scenario : Scenario
    interfaces : mapping
        ``{instance: FmuInterface}`` as the scenario sees them (mapped names).

    Returns
    -------
    list of str
        ``"<scenario>: the trajectory of <controller> leaves the axial clearance of <plant>
        (0.0003 m) first at t = 0.0123 s (X = 0.0003 m): expect a touchdown"``.
    """
    from maglev_control.trajectory import FLAT_OUTPUTS, Reference, TrajectoryError, effective_trajectory
    from maglev_shaft import ShaftModel, ShaftParameters
    from maglev_shaft.contact import contact_margins

    from ..status import expected_outcomes

    if "touchdown" in expected_outcomes(getattr(scenario, "metrics", {}) or {}):
        return []
    specs = {s.name: s for s in scenario.instances}
    refs: dict[str, Any] = {}
    plants: dict[str, tuple[float, ...]] = {}
    for name, iface in interfaces.items():
        spec = specs[name]
        if "trajectory" in iface.variables:
            try:
                preset = _value(spec, iface, "trajectory_preset") if "trajectory_preset" in iface.variables else 0
                refs[name] = Reference(effective_trajectory(str(_value(spec, iface, "trajectory") or "{}"),
                                                            int(preset or 0)))
            except TrajectoryError:
                continue                     # the controller reports it at initialization
        if all(v in iface.variables for v in _PLANT):
            try:
                plants[name] = tuple(float(_value(spec, iface, v)) for v in _PLANT)
            except (TypeError, ValueError):
                continue
    out: list[str] = []
    for pname, (c_rad, c_ax, l_fv, l_fh) in plants.items():
        try:
            model = ShaftModel(ShaftParameters(l_fv=l_fv, l_fh=l_fh))
        except ValueError:
            continue                         # the plant reports impossible parameters
        S = model.S[0::2, :5]                # the planes' rows of (3), to name the coordinate
        packed = model.packed_with(clearance_radial=c_rad, clearance_axial=c_ax)

        def margins(r: np.ndarray, model: Any = model, packed: np.ndarray = packed) -> np.ndarray:
            planes = model.displacements(r)[:, 0::2]         # s_p of the five pairs, (3)
            return np.array([contact_margins.py_func(packed, s.tolist()) for s in planes])

        for cname, ref in refs.items():
            hit = ref.first_exit(margins)
            if hit is None:
                continue
            t, which = hit
            q = ref.evaluate(np.array([t]))[0][0, :5]
            rows = (0,) if which == 0 else ((1, 3) if which == 1 else (2, 4))
            axis = int(np.argmax(np.abs(S[list(rows)] * q).max(axis=0)))
            limit = c_ax if which == 0 else c_rad
            out.append(f"{scenario.name}: the trajectory of {cname} leaves {_MARGINS[which]} of "
                       f"{pname} ({limit:.6g} m) first at t = {t:.6g} s ({FLAT_OUTPUTS[axis]} = "
                       f"{q[axis]:.6g}): expect a touchdown")
    return out
