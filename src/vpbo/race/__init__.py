"""vpbo.race."""

from vpbo.race.runner import LOG_FIELDS, LapResult, RaceConfig, RaceLog, run_race
from vpbo.race.scenario import CONTROLLERS, RaceSetup, SetupOptions, make_controller, make_setup

__all__ = [
    'CONTROLLERS', 'LOG_FIELDS', 'LapResult', 'RaceConfig', 'RaceLog', 'RaceSetup', 'SetupOptions',
    'make_controller', 'make_setup', 'run_race',
]
