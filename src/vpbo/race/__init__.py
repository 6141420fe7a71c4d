"""vpbo.race."""

from vpbo.race.runner import LOG_FIELDS, LapResult, RaceConfig, RaceLog, run_race
from vpbo.race.setup import TIMEOUT_FACTOR, RaceSetup, SetupOptions, make_controller, make_setup

__all__ = [
    'LOG_FIELDS', 'TIMEOUT_FACTOR', 'LapResult', 'RaceConfig', 'RaceLog', 'RaceSetup', 'SetupOptions',
    'make_controller', 'make_setup', 'run_race',
]
