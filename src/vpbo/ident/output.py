"""What ``vpbo identify`` writes: the vehicle YAML and its sidecar JSON of standard errors.

The YAML names every field of :class:`~vpbo.vehicle.VehicleParams` (so it reads back as the same
car whatever the preset), with one comment line per identified parameter above: its value, its
standard error, or why it stayed at the base car's value. The command latency is no vehicle
field: it is in the comments and the sidecar, for ``--latency``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import fields
from pathlib import Path

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.ident.identify import Identification
from vpbo.ident.model import PARAMS
from vpbo.ident.validate import Validation

__all__ = ["sidecar_path", "vehicle_yaml", "write_outputs"]


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def vehicle_yaml(ident: Identification) -> str:
    """The vehicle YAML of the identified car, with the estimates as comments."""
    vp = ident.vehicle
    lines = ["# Vehicle identified by vpbo identify from "
             + ", ".join(d.log.source for d in ident.data) + ".",
             f"# Command latency {_fmt(ident.car.latency)} s (not a vehicle field: race with --latency "
             f"{ident.car.latency:.3f}).", "# parameter: value +- standard error, or why it is the base car's:"]
    for e in ident.estimates:
        unit = PARAMS[e.name].unit
        if e.determined:
            lines.append(f"#   {e.name} = {_fmt(e.value)} +- {_fmt(e.se)} {unit}")
        elif e.fitted:
            lines.append(f"#   {e.name} = {_fmt(e.value)} +- {_fmt(e.se)} {unit} ({e.reason})")
        else:
            lines.append(f"#   {e.name} = {_fmt(e.value)} {unit} (base; {e.reason})")
    if not vp.linear_tyres:
        lines.append("# mu is the larger axle grip mu d; d_f, d_r scale each axle's peak to it.")
    for f in fields(vp):
        value = getattr(vp, f.name)
        if isinstance(value, bool):
            text = "true" if value else "false"
        else:
            text = value if isinstance(value, str) else repr(float(value))
        lines.append(f"{f.name}: {text}")
    return "\n".join(lines) + "\n"


def sidecar_path(out: str | os.PathLike[str]) -> Path:
    """The sidecar JSON next to the vehicle YAML ``out``: ``<stem>.identification.json``."""
    p = Path(out)
    return p.with_name(p.stem + ".identification.json")


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def write_outputs(ident: Identification, out: str | os.PathLike[str],
                  validation: dict[str, Validation] | None = None) -> tuple[Path, Path]:
    """Write the vehicle YAML to ``out`` and the sidecar JSON next to it; returns both paths."""
    p = Path(out)
    atomic_write_text(p, vehicle_yaml(ident))
    record = {
        "logs": [d.log.source for d in ident.data],
        "latency": ident.car.latency,
        "tyre_model": ident.vehicle.tyre_model,
        "parameters": [
            {"name": e.name, "label": PARAMS[e.name].label, "unit": PARAMS[e.name].unit, "value": e.value,
             "standard_error": _finite(e.se), "base": e.base, "status": e.status, "determined": e.determined,
             "reason": e.reason}
            for e in ident.estimates
        ],
        "stages": [{"stage": s, "evaluations": n, "cost": c} for s, n, c in ident.stages],
        "validation": {
            name: {"windows": v.windows, "horizon": v.horizon, "mean_rms_position_error": _finite(v.mean_rms),
                   "mean_final_position_error": _finite(v.mean_final)}
            for name, v in (validation or {}).items()
        },
    }
    side = sidecar_path(p)
    atomic_write_text(side, json.dumps(to_jsonable(record), indent=2) + "\n")
    return p, side
