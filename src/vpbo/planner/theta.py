"""θ, the paper's nine planner parameters: names, bounds, the horizon rule, the range check, and
the params file, a tuned planner's θ as written by ``vpbo tune`` and read by ``vpbo race``.

The params file's format (JSON)::

    {
      "planner": "vpmpcc",               # or "mpcc"
      "theta": {"N_p": 24, "q_v": 2.1, "gamma": 2.1, "q_con": 4.2, "q_lag": 1.8,
                "q_dv": 12.0, "q_ddelta": 13.8, "q_dvp": 6.0, "xi": 0.21},
      "track": "four_corners",           # the track it was tuned on
      "info": {...}                      # optional: objective, J, lap time, versions
    }

Missing, unknown or out-of-range values are a :class:`~vpbo.errors.ParamsError`
naming the file and the value.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from vpbo._config import Integer, Range, atomic_write_text, check_fields, checked, parse_json, read_text
from vpbo.control import OCP_PLANNERS
from vpbo.errors import ParamsError, show
from vpbo.vehicle import VehicleParams

THETA_NAMES: tuple[str, ...] = (
    "N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi",
)
"""Names of the nine planner parameters, in the paper's order."""

THETA_LOWER: tuple[float, ...] = (0.1, 1.0, 1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 0.01)
"""The paper's lower bounds of θ (θ₁ is the horizon as a fraction of D_ref)."""

THETA_UPPER: tuple[float, ...] = (1.0, 50.0, 10.0, 10.0, 10.0, 20.0, 50.0, 20.0, 0.4)
"""The paper's upper bounds of θ."""


HORIZON_RANGE: tuple[int, int] = (2, 120)
"""Allowed horizon N_p [stages]."""

_WEIGHT = Range(0.0)
"""The rule of θ's weights: finite and >= 0 (the paper's bounds are :func:`check_theta_range`'s)."""


@dataclass(frozen=True)
class Theta:
    """The planner's tunable parameters (the paper's θ).

    Attributes
    ----------
    N_p
        Prediction horizon [stages of T_s].
    q_v
        Weight of the velocity-prediction term f_VP (eq. 5) [-]; unused by MPCC.
    gamma
        Weight of the projected-velocity reward (eq. 3) [-].
    q_con, q_lag
        Weights of the normalised contouring and lag errors [-].
    q_dv, q_ddelta, q_dvp
        Weights of the changes of v [s^2/m^2], δ [1/rad^2] and v_p between stages.
    xi
        Corridor factor [-]: how much of the lateral room around the reference
        line the plan may use (see :attr:`PlannerSpec.corridor_mode`).
    """

    N_p: int = checked(20, Integer(*HORIZON_RANGE))
    q_v: float = checked(3.0, _WEIGHT)
    gamma: float = checked(6.0, _WEIGHT)
    q_con: float = checked(3.9, _WEIGHT)
    q_lag: float = checked(1.0, _WEIGHT)
    q_dv: float = checked(19.0, _WEIGHT)
    q_ddelta: float = checked(28.0, _WEIGHT)
    q_dvp: float = checked(15.7, _WEIGHT)
    xi: float = checked(0.3, Range(0.0, 1.0, closed="right"))

    def __post_init__(self) -> None:
        check_fields(self, error=ParamsError)

    def to_dict(self) -> dict[str, float]:
        """θ by name (``N_p`` as an int)."""
        return {name: getattr(self, name) for name in THETA_NAMES}

    @classmethod
    def from_dict(cls, data: dict[str, object], source: str = "params") -> Theta:
        """Build θ from a mapping of all nine names; unknown or missing names are errors."""
        unknown = sorted(set(data) - set(THETA_NAMES))
        if unknown:
            raise ParamsError(f"{source}: unknown parameter {show(unknown[0])}")
        missing = [n for n in THETA_NAMES if n not in data]
        if missing:
            raise ParamsError(f"{source}: missing parameter {show(missing[0])}")
        values = dict(data)
        n_p = values["N_p"]
        if isinstance(n_p, float) and n_p.is_integer():
            values["N_p"] = int(n_p)
        try:
            return cls(**values)  # type: ignore[arg-type]
        except ParamsError as exc:
            raise ParamsError(f"{source}: {exc}") from None


def horizon_from_fraction(theta1: float, reference_length: float) -> int:
    """The paper's horizon rule ``N_p = floor(θ₁ · D_ref)`` [stages]."""
    return max(2, int(math.floor(theta1 * reference_length)))


PLANNERS: tuple[str, ...] = OCP_PLANNERS
"""Planners a params file can describe."""

def check_theta_range(theta: Theta, source: str = "params") -> None:
    """Raise :class:`ParamsError` if a weight lies outside the paper's bounds.

    The horizon must lie in :data:`HORIZON_RANGE`; the other eight values in
    the paper's bounds (:data:`~vpbo.planner.spec.THETA_LOWER` /
    :data:`~vpbo.planner.spec.THETA_UPPER`), except that q_v may be 0 for MPCC.
    """
    lo, hi = HORIZON_RANGE
    if not lo <= theta.N_p <= hi:
        raise ParamsError(f"{source}: N_p = {theta.N_p} is outside [{lo}, {hi}]")
    for name, low, high in zip(THETA_NAMES[1:], THETA_LOWER[1:], THETA_UPPER[1:]):
        value = getattr(theta, name)
        if name == "q_v" and value == 0.0:
            continue
        if not low <= value <= high:
            raise ParamsError(f"{source}: {name} = {value} is outside [{low}, {high}]")


@dataclass(frozen=True)
class ParamsFile:
    """A planner choice and its θ.

    Attributes
    ----------
    planner
        ``"vpmpcc"`` or ``"mpcc"``.
    theta
        The nine parameters.
    track
        Name of the track the parameters were tuned on.
    info
        Free-form provenance (objective, J, lap time, versions).
    """

    planner: str
    theta: Theta
    track: str = ""
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ParamsError(f"planner must be one of {', '.join(PLANNERS)}, got {show(self.planner)}")

    def to_json(self) -> str:
        """The file's text."""
        body = {"planner": self.planner, "theta": self.theta.to_dict(), "track": self.track,
                "info": self.info}
        return json.dumps(body, indent=2, allow_nan=False) + "\n"

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the file atomically."""
        atomic_write_text(path, self.to_json())

    @classmethod
    def from_dict(cls, data: Any, source: str = "params") -> ParamsFile:
        """Validate a parsed params mapping."""
        if not isinstance(data, dict):
            raise ParamsError(f"{source}: expected a JSON object")
        unknown = sorted(set(data) - {"planner", "theta", "track", "info"})
        if unknown:
            raise ParamsError(f"{source}: unknown key {show(unknown[0])}")
        for key in ("planner", "theta"):
            if key not in data:
                raise ParamsError(f"{source}: missing key {show(key)}")
        if not isinstance(data["theta"], dict):
            raise ParamsError(f"{source}: 'theta' must be an object of the nine parameters")
        for name, value in data["theta"].items():
            if isinstance(value, float) and not math.isfinite(value):
                raise ParamsError(f"{source}: {name} must be finite")
        theta = Theta.from_dict(data["theta"], source)
        check_theta_range(theta, source)
        info = data.get("info", {})
        if not isinstance(info, dict):
            raise ParamsError(f"{source}: 'info' must be an object")
        track = data.get("track", "")
        if not isinstance(track, str):
            raise ParamsError(f"{source}: 'track' must be a string")
        try:
            return cls(planner=data["planner"], theta=theta, track=track, info=info)
        except ParamsError as exc:
            raise ParamsError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ParamsFile:
        """Read and validate a params file."""
        p = Path(path)
        data = parse_json(read_text(p, ParamsError), str(p), ParamsError)
        return cls.from_dict(data, str(p))


def default_params(planner: str, track: str | None = None, vehicle: VehicleParams | None = None) -> ParamsFile:
    """The shipped parameters of ``planner``.

    Parameters
    ----------
    planner
        ``"vpmpcc"`` or ``"mpcc"``.
    track
        Name of a built-in track, or ``None``. When vpbo ships parameters
        tuned on that track (:func:`tuned_tracks`), those are returned;
        otherwise the generic default, which races every built-in track.
    vehicle
        The car (default: the default car). For a car that equals a preset
        with parameters of its own (``data/tuned/<preset>/``), those are
        returned: ``<track>_<planner>.json`` for the track, else
        ``default_<planner>.json``; any other car gets the parameters above.

    Returns
    -------
    ParamsFile
        The planner, θ, the track it was tuned on and where it came from.
    """
    if planner not in PLANNERS:
        raise ParamsError(f"planner must be one of {', '.join(PLANNERS)}, got {show(planner)}")
    data = resources.files("vpbo") / "data"
    preset = _preset_of(vehicle)
    if preset is not None and preset != "f1tenth":
        own = data / "tuned" / preset
        for name in ((f"{track}_{planner}.json",) if track is not None else ()) + (f"default_{planner}.json",):
            ref = own / name
            if ref.is_file():
                return ParamsFile.from_dict(json.loads(ref.read_text(encoding="utf-8")), f"tuned/{preset}/{name}")
    if track is not None and track in tuned_tracks(planner):
        ref = data / "tuned" / f"{track}_{planner}.json"
        return ParamsFile.from_dict(json.loads(ref.read_text(encoding="utf-8")), f"tuned/{track}_{planner}.json")
    ref = data / f"default_{planner}.json"
    return ParamsFile.from_dict(json.loads(ref.read_text(encoding="utf-8")), f"default_{planner}.json")


def _preset_of(vehicle: VehicleParams | None) -> str | None:
    """The name of the preset ``vehicle`` equals, ``"f1tenth"`` for ``None``, else ``None``."""
    if vehicle is None:
        return "f1tenth"
    return next((n for n in VehicleParams.preset_names() if VehicleParams.preset(n) == vehicle), None)


def tuned_tracks(planner: str) -> tuple[str, ...]:
    """Built-in tracks with shipped parameters of ``planner`` tuned on them (sorted names)."""
    folder = resources.files("vpbo") / "data" / "tuned"
    suffix = f"_{planner}.json"
    if not folder.is_dir():
        return ()
    return tuple(sorted(f.name[: -len(suffix)] for f in folder.iterdir() if f.name.endswith(suffix)))
