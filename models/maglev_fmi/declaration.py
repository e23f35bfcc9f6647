"""One FMU's interface, declared once: its parameters, its ports and its sampling period.

Each FMU of the project has one :class:`FmuDeclaration`, written where its model lives
(``maglev_plant.interface``, ``maglev_control.interface``).  Everything FMU-side is read from
it:

* the slave's FMI variables (:meth:`maglev_fmi.ModelSlave.declare_interface`), in the order of
  the declaration, which is the order of the value references;
* the packed layouts the slaves read and write (:meth:`FmuDeclaration.layout`: the names of one
  or more port groups, in declared order);
* through the slave, ``modelDescription.xml`` (units, enumerations, ``min``/``max``; the build,
  ``orchestrator.fmu_build.build``) and the sampling period the master checks (the build writes
  it as a vendor annotation, ``orchestrator.fmu_interface``);
* the interface reference ``docs/interface.md`` (``orchestrator.fmu_build.interface_doc``).

The FMI state table is declared once for every FMU, in :mod:`maglev_fmi.states`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

__all__ = ["Port", "FmuDeclaration", "CAUSALITIES"]

#: the causalities of a port (parameters are declared by their own table)
CAUSALITIES = ("input", "output")


@dataclass(frozen=True)
class Port:
    """One input or output of an FMU (an FMI ``Real`` with ``continuous`` variability).

    Attributes
    ----------
    name : str
        Variable name in ``modelDescription.xml``.
    causality : {"input", "output"}
    unit : str
        SI unit (a key of :data:`maglev_fmi.UNIT_DEFINITIONS`).
    description : str
    group : str
        The packed layout the port belongs to (:meth:`FmuDeclaration.layout`).
    start : float
        Start value of an input; an output's value is computed (``initial="calculated"``).
    nonfinite_ok : bool
        An input that may be NaN or Inf (a failed sensor, handled by the model); every other
        non-finite input makes ``fmi2DoStep`` refuse the step.
    """

    name: str
    causality: str
    unit: str
    description: str
    group: str
    start: float = 0.0
    nonfinite_ok: bool = False


@dataclass(frozen=True)
class FmuDeclaration:
    """The interface of one FMU.

    Attributes
    ----------
    model_name : str
        The FMU's model name (and model identifier).
    parameters : tuple
        The parameter table (``maglev_shaft.parameters.ParameterSpec``: ``name``, ``default``,
        ``unit``, ``description``, ``kind``, ``variability``, ``enumeration``, ``minimum``,
        ``maximum``), in FMU order; declared before the ports.
    ports : tuple of Port
        Inputs and outputs in FMU order.
    sampling_period : str or None
        The parameter that is the FMU's sampling period ``Ta``: the communication step must
        divide it (docs/design.md section 7); ``None`` for a continuous model.

    Raises
    ------
    ValueError
        A name declared twice, an unknown causality, or a sampling period that names no Real
        parameter.
    """

    model_name: str
    parameters: tuple[Any, ...]
    ports: tuple[Port, ...]
    sampling_period: Optional[str] = None

    def __post_init__(self) -> None:
        names = [p.name for p in self.parameters] + [p.name for p in self.ports]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"{self.model_name}: declared twice: {', '.join(twice)}")
        odd = [p.name for p in self.ports if p.causality not in CAUSALITIES]
        if odd:
            raise ValueError(f"{self.model_name}: ports with a causality other than input/output: {odd}")
        if self.sampling_period is not None and not any(
                p.name == self.sampling_period and p.kind == "Real" for p in self.parameters):
            raise ValueError(f"{self.model_name}: the sampling period {self.sampling_period!r} is no Real parameter")

    @property
    def inputs(self) -> tuple[str, ...]:
        """The input names in declared order."""
        return tuple(p.name for p in self.ports if p.causality == "input")

    @property
    def outputs(self) -> tuple[str, ...]:
        """The output names in declared order."""
        return tuple(p.name for p in self.ports if p.causality == "output")

    @property
    def groups(self) -> tuple[str, ...]:
        """The port groups in the order of their first port."""
        return tuple(dict.fromkeys(p.group for p in self.ports))

    @property
    def nonfinite_inputs(self) -> frozenset[str]:
        """Inputs that may be NaN or Inf (:attr:`Port.nonfinite_ok`)."""
        return frozenset(p.name for p in self.ports if p.causality == "input" and p.nonfinite_ok)

    def layout(self, *groups: str) -> tuple[str, ...]:
        """The names of the ports of ``groups``, group after group, each in declared order:
        the order in which a slave packs those values.

        Raises
        ------
        KeyError
            A group that the declaration does not have.
        """
        unknown = [g for g in groups if g not in self.groups]
        if unknown:
            raise KeyError(f"{self.model_name} has no port group {', '.join(map(repr, unknown))}; "
                           f"its groups: {', '.join(self.groups)}")
        return tuple(p.name for g in groups for p in self.ports if p.group == g)

    def port(self, name: str) -> Port:
        """The port ``name`` (``KeyError`` if there is none)."""
        for p in self.ports:
            if p.name == name:
                return p
        raise KeyError(f"{self.model_name} has no port {name!r}")
