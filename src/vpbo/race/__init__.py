"""vpbo.race."""

from vpbo.race.runner import LOG_FIELDS, LapResult, RaceConfig, RaceLog, run_race
from vpbo.race.scenario import RaceSetup, SetupOptions, make_controller, make_setup

__all__ = [
    'LOG_FIELDS', 'LapResult', 'RaceConfig', 'RaceLog', 'RaceSetup', 'SetupOptions',
    'make_controller', 'make_setup', 'run_race',
]
