"""Plant side of the project: time integration of the shaft model and its FMI adapter."""
from .simulator import InitialState, PlantInputs, ShaftSimulator, SimulationError

__all__ = ["InitialState", "PlantInputs", "ShaftSimulator", "SimulationError"]
