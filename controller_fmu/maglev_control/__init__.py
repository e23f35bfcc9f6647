"""Controller side: reference trajectories, observers, discrete flatness-based laws (no FMI)."""
from .controller import (
                         MEAN_VALUE,
                         QUASI_CONTINUOUS,
                         ControllerOutput,
                         ControllerSettings,
                         DiscreteFlatnessController,
                         Measurement,
)
from .trajectory import FLAT_OUTPUTS, Reference, TrajectoryError

__all__ = ["ControllerOutput", "ControllerSettings", "DiscreteFlatnessController", "FLAT_OUTPUTS",
           "MEAN_VALUE", "Measurement", "QUASI_CONTINUOUS", "Reference", "TrajectoryError"]
