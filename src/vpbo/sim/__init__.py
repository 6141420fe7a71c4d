"""vpbo.sim."""

from vpbo.sim.simulator import (
    STATE_NAMES,
    CarState,
    EventKind,
    SimConfig,
    SimEvent,
    Simulator,
    StepResult,
    dynamic_rhs,
    scaled_vehicle,
)

__all__ = [
    'CarState', 'EventKind', 'STATE_NAMES', 'SimConfig', 'SimEvent', 'Simulator', 'StepResult', 'dynamic_rhs',
    'scaled_vehicle',
]
