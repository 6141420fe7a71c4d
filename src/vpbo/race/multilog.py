"""The record of a race of several cars: each car's log, the contacts, the overtakes and the gaps.

Every car's :class:`~vpbo.race.RaceLog` logs the same instants (one row per
log substep from ``t = 0``, for as long as the car races), and its
``progress`` column is the car's progress along the track's centerline from
the common start line. Row ``i`` of every log is therefore the same instant,
and from these columns:

* the **order** at an instant is the cars sorted by progress, largest first;
* an **overtake** is a change of order of two cars: car ``a`` passes car
  ``b`` at the first sample where ``a``'s progress exceeds ``b``'s after a
  sample where it was below it (it is recorded where ``a`` is then); a car
  that laps another was ahead by progress already, so lapping is not an
  overtake;
* the **gap** of a car at an instant is its distance behind the leader
  (the car with the most progress), in metres of progress, and in seconds:
  the time since the leader was where the car is now (NaN while the car has
  not yet reached the leader's first logged progress, such as a car that
  started behind a leader's start).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.race.runner import RaceLog


@dataclass(frozen=True)
class Contact:
    """Two cars' footprints touching: the first instant of a contact.

    Attributes
    ----------
    t
        Time [s].
    cars
        Indices of the two cars, the lower first.
    x, y
        Midpoint of their centres of gravity [m].
    s
        Arc length of that midpoint on the track's centerline [m].
    """

    t: float
    cars: tuple[int, int]
    x: float
    y: float
    s: float


@dataclass(frozen=True)
class Overtake:
    """A change of order: car ``car`` passes car ``passed``.

    Attributes
    ----------
    t
        Time of the first sample with the new order [s].
    car, passed
        Indices of the passing and the passed car.
    s
        Arc length on the track's centerline of the passing car then [m].
    x, y
        Its position then [m].
    lap
        Its lap then [-], from 0.
    """

    t: float
    car: int
    passed: int
    s: float
    x: float
    y: float
    lap: int


@dataclass(frozen=True)
class MultiRaceLog:
    """Everything recorded in one race of several cars.

    Attributes
    ----------
    names
        Name of each car (``"ego"``, ``"vtapp:0.85"``, ...).
    logs
        Each car's log (its laps, its samples with ``progress`` from the
        common start line), in the order of the cars.
    contacts
        The contacts, in time order.
    laps
        Laps of the leader that end the race [-].
    track_length
        Length of the track's centerline [m].
    end
        Why the race ended: ``"laps"`` (the leader's last lap),
        ``"contact"`` (the first contact, when the race stops there) or
        ``"stopped"`` (every car stopped by a failure).
    start_line
        Arc length of the start line on the track's centerline [m]
        (progress 0).
    """

    names: tuple[str, ...]
    logs: tuple[RaceLog, ...]
    contacts: tuple[Contact, ...]
    laps: int
    track_length: float
    end: str
    start_line: float = 0.0

    def _aligned(self) -> tuple[np.ndarray, np.ndarray]:
        """Times (T,) and progress (T, cars) of the common samples; NaN after a car stopped."""
        n = max((log.samples.shape[0] for log in self.logs), default=0)
        longest = max(self.logs, key=lambda log: log.samples.shape[0])
        t = longest.column("t")[:n] if n else np.zeros(0)
        prog = np.full((n, len(self.logs)), np.nan)
        for k, log in enumerate(self.logs):
            col = log.column("progress")
            prog[: col.size, k] = col
        return t, prog

    def overtakes(self) -> tuple[Overtake, ...]:
        """Every change of order between two cars that both still race (see the module notes)."""
        _, prog = self._aligned()
        found: list[Overtake] = []
        for a in range(len(self.logs)):
            for b in range(len(self.logs)):
                if a == b:
                    continue
                diff = prog[:, a] - prog[:, b]
                ok = np.isfinite(diff) & (diff != 0.0)
                idx = np.nonzero(ok)[0]
                sign = np.sign(diff[idx])
                for j in np.nonzero((sign[1:] > 0) & (sign[:-1] < 0))[0]:
                    i = int(idx[j + 1])
                    log = self.logs[a]
                    found.append(Overtake(
                        t=float(log.column("t")[i]), car=a, passed=b,
                        s=float((self.start_line + log.column("progress")[i]) % self.track_length),
                        x=float(log.column("x")[i]), y=float(log.column("y")[i]),
                        lap=int(log.column("lap")[i])))
        return tuple(sorted(found, key=lambda o: (o.t, o.car)))

    def order(self, index: int) -> tuple[int, ...]:
        """The cars still racing at sample ``index``, leader first."""
        _, prog = self._aligned()
        row = prog[index]
        return tuple(int(k) for k in sorted(np.nonzero(np.isfinite(row))[0], key=lambda k: -row[k]))

    def gaps(self, every: float = 0.5) -> dict[str, Any]:
        """The gap of every car to the leader over time (see the module notes).

        Parameters
        ----------
        every
            Spacing of the reported instants [s].

        Returns
        -------
        dict
            ``"t"``: the instants [s], shape (K,); ``"leader"``: the leading
            car at each; ``"distance"`` and ``"time"``: per car, the gap [m]
            and [s] at each instant (NaN when it is not racing or not defined).
        """
        t, prog = self._aligned()
        if t.size == 0:
            return {"t": [], "leader": [], "distance": [[] for _ in self.logs], "time": [[] for _ in self.logs]}
        dt = float(t[1] - t[0]) if t.size > 1 else every
        stride = max(1, round(every / dt))
        rows = np.arange(stride - 1, t.size, stride)
        dist = np.full((rows.size, len(self.logs)), np.nan)
        time = np.full_like(dist, np.nan)
        leaders: list[int] = []
        for r, i in enumerate(rows):
            row = prog[i]
            live = np.isfinite(row)
            if not live.any():
                leaders.append(-1)
                continue
            lead = int(np.nanargmax(row))
            leaders.append(lead)
            history = np.maximum.accumulate(prog[: i + 1, lead])
            for k in np.nonzero(live)[0]:
                dist[r, k] = row[lead] - row[k]
                if row[k] >= history[0]:
                    time[r, k] = float(t[i] - np.interp(row[k], history, t[: i + 1]))
        return {"t": t[rows].tolist(), "leader": leaders, "distance": dist.T.tolist(), "time": time.T.tolist()}

    def lap_table(self) -> list[list[float]]:
        """Lap times [s] of every car, one list per car (NaN for a failed lap)."""
        return [[lap.lap_time for lap in log.laps] for log in self.logs]

    def summary(self, every: float = 0.5) -> dict[str, Any]:
        """The race as plain types: cars (summary and laps), contacts, overtakes and gaps every ``every`` s."""
        return {
            "end": self.end, "laps": self.laps, "track_length": self.track_length, "start_line": self.start_line,
            "cars": [{"name": name, "summary": log.summary(), "laps": [asdict(lap) for lap in log.laps]}
                     for name, log in zip(self.names, self.logs, strict=True)],
            "contacts": [asdict(c) for c in self.contacts],
            "overtakes": [asdict(o) for o in self.overtakes()],
            "gaps": self.gaps(every),
        }

    def write(self, directory: str | os.PathLike[str], context: dict[str, object] | None = None) -> list[Path]:
        """Write the first car's log as :meth:`RaceLog.write` does, every other car's into ``car<k>/``,
        and the race (:meth:`summary`) into ``race.json``.

        Returns
        -------
        list of Path
            The files written.
        """
        out = Path(directory)
        paths = list(self.logs[0].write(out, context))
        for k, log in enumerate(self.logs[1:], start=1):
            paths += list(log.write(out / f"car{k}", {"name": self.names[k]}))
        race = out / "race.json"
        atomic_write_text(race, json.dumps(to_jsonable(self.summary()), indent=2) + "\n")
        return [*paths, race]

    def __repr__(self) -> str:
        cars = ", ".join(f"{n} {log.completed_laps} laps" for n, log in zip(self.names, self.logs, strict=True))
        return f"MultiRaceLog({cars}; {len(self.contacts)} contacts; ended by {self.end})"
