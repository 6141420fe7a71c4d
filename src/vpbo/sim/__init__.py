"""vpbo.sim."""

from vpbo.sim.config import SimConfig
from vpbo.sim.dynamics import dynamic_rhs, scaled_vehicle
from vpbo.sim.simulator import STATE_NAMES, CarState, EventKind, SimEvent, Simulator, StepResult

__all__ = [
    'CarState', 'EventKind', 'STATE_NAMES', 'SimConfig', 'SimEvent', 'Simulator', 'StepResult', 'dynamic_rhs',
    'scaled_vehicle',
]
