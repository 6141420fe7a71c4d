"""vpbo.race."""

from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
from vpbo.race.multilog import MultiRaceLog
from vpbo.race.runner import RaceLog, run_race
from vpbo.race.setup import TIMEOUT_FACTOR, RaceSetup, SetupOptions, make_controller, make_setup
from vpbo.race.stepper import LOG_FIELDS, CarStepper, LapResult, RaceConfig

__all__ = [
    'LOG_FIELDS', 'TIMEOUT_FACTOR', 'CarStepper', 'LapResult', 'MultiRaceConfig', 'MultiRaceLog', 'RaceCar',
    'RaceConfig', 'RaceLog', 'RaceSetup', 'SetupOptions', 'StartSlot', 'make_controller', 'make_setup',
    'run_multi_race', 'run_race',
]
