"""vpbo.race."""

from vpbo.race.runner import RaceLog, run_race
from vpbo.race.setup import TIMEOUT_FACTOR, RaceSetup, SetupOptions, make_controller, make_setup
from vpbo.race.stepper import LOG_FIELDS, CarStepper, LapResult, RaceConfig

__all__ = [
    'LOG_FIELDS', 'TIMEOUT_FACTOR', 'CarStepper', 'LapResult', 'RaceConfig', 'RaceLog', 'RaceSetup', 'SetupOptions',
    'make_controller', 'make_setup', 'run_race',
]
