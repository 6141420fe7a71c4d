"""Identification of the car from its driving logs (``vpbo identify``).

* :mod:`~vpbo.ident.logs`: drive logs (CSV, ``vpbo race`` logs, ROS bags) and their resampling;
* :mod:`~vpbo.ident.model`: the parameter vector and open-loop predictions with the plant's own
  right-hand side;
* :mod:`~vpbo.ident.segments`: the fit segments and the windows held out;
* :mod:`~vpbo.ident.fit`: one stage of multiple-shooting robust least squares, standard errors;
* :mod:`~vpbo.ident.excitation`: what the logs excite, and why the rest is not determined;
* :mod:`~vpbo.ident.identify`: the stages, :func:`identify`;
* :mod:`~vpbo.ident.validate`: the 1 s open-loop prediction error on held-out windows;
* :mod:`~vpbo.ident.plan`: the maneuver set and a way to drive it on the simulator;
* :mod:`~vpbo.ident.output`: the vehicle YAML and its sidecar JSON.
"""

from vpbo.ident.fit import FitSettings, ParamEstimate
from vpbo.ident.identify import Identification, identify
from vpbo.ident.logs import CSV_COLUMNS, DriveLog, load_log
from vpbo.ident.model import PARAMS, Car
from vpbo.ident.plan import MANEUVERS, drive_in_simulator, plan_commands, plan_text
from vpbo.ident.validate import Validation, validate

__all__ = ["CSV_COLUMNS", "MANEUVERS", "PARAMS", "Car", "DriveLog", "FitSettings", "Identification",
           "ParamEstimate", "Validation", "drive_in_simulator", "identify", "load_log", "plan_commands",
           "plan_text", "validate"]
