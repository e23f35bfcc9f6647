"""Plant side of the project: time integration of the shaft model and its FMI adapter."""
from .simulator import InitialState, PlantEffects, PlantInputs, ShaftSimulator, SimulationError

__all__ = ["InitialState", "PlantEffects", "PlantInputs", "ShaftSimulator", "SimulationError"]
