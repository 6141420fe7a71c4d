"""Tuning on the car: the optimizer driven from outside, one proposal and one driven lap log at a time.

A *car run* is a tuning run directory (the same files as ``vpbo tune``'s: ``evaluations.jsonl``,
``settings.json``, ``best.json``, ``summary.json``) whose evaluations are laps driven by the real
car. :meth:`CarRun.ask` proposes the next θ and writes it as a params file
``proposals/<id>.json``; the team drives it and hands the car's log to :meth:`CarRun.tell`, which
scores it with the objective of ``vpbo tune`` (:func:`~vpbo.tuning.laplog.score_lap_log`) and
appends the record to the log. Any number of proposals may be outstanding (they are the
optimizer's pending points, as with several evaluations in flight in ``vpbo tune``); every
command re-reads the directory, so a run continues across days and machines.

Files beside those of a tuning run
----------------------------------
``car.json``
    The track as it was given (a file path, made absolute, or a built-in name) and its
    smoothing tolerance, so that later commands load the same track.
``proposals.json``
    The number of proposals made and the outstanding ones: id, proposal order and the point.
``proposals/<id>.json``
    The params file of each proposal (what ``vpbo race --params`` and the car's planner read).

With one proposal outstanding at a time the run is, evaluation for evaluation, the run of
``vpbo tune --workers 1`` with the same settings: the optimizer is rebuilt from the log for every
proposal, which gives the proposal of the uninterrupted run.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import Integer, atomic_write_text, check_value
from vpbo.bo import Trial
from vpbo.errors import ConfigError, LogError
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.laplog import read_lap_log, score_lap_log
from vpbo.tuning.log import LOG_NAME, EvaluationRecord
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import TuningResult
from vpbo.tuning.resume import SETTINGS_NAME, StoredRun
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy

__all__ = ["CAR_NAME", "PROPOSALS_DIR", "PROPOSALS_NAME", "CarRun", "Proposal"]

CAR_NAME = "car.json"
"""File of the track the run was started on."""

PROPOSALS_NAME = "proposals.json"
"""File of the outstanding proposals."""

PROPOSALS_DIR = "proposals"
"""Folder of the proposals' params files."""


@dataclass(frozen=True)
class Proposal:
    """A θ proposed for the car.

    Attributes
    ----------
    id
        Its id (the proposal order, four digits).
    asked
        1-based proposal order [-].
    x
        The point of the search space.
    path
        Its params file.
    """

    id: str
    asked: int
    x: tuple[float, ...]
    path: Path


def _read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LogError(f"{path}: missing; {what}") from None
    except (OSError, ValueError):
        raise LogError(f"{path}: not a valid JSON file") from None


class CarRun:
    """A tuning run on the car (see the module docstring).

    Parameters
    ----------
    out_dir
        The run directory, made by :meth:`create`.

    Raises
    ------
    LogError
        Not a car run, or its files are corrupt.
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.out_dir = Path(out_dir)
        car = _read_json(self.out_dir / CAR_NAME, "not a car run (start one with vpbo ask RUN_DIR --track TRACK)")
        stored = StoredRun.read(self.out_dir)
        if stored is None:
            raise LogError(f"{self.out_dir / SETTINGS_NAME}: the run's settings are missing")
        settings = stored.tuning_settings()
        try:
            self.track_spec, self.smooth = str(car["track"]), car.get("smooth")
            self.planner = str(stored.data["planner"])
        except (KeyError, TypeError):
            raise LogError(f"{self.out_dir}: {CAR_NAME} or {SETTINGS_NAME} lacks a field") from None
        if settings is None:
            raise LogError(f"{self.out_dir}: {SETTINGS_NAME} lacks a field")
        self.settings = settings
        track = load_track(self.track_spec, smooth=self.smooth)
        self.setup = make_setup(track, self.planner, self.settings.vehicle, options=self.settings.setup)
        self.problem = TuningProblem.from_settings(self.setup, self.settings)

    @classmethod
    def create(
        cls, out_dir: str | os.PathLike[str], track: str, settings: TuningSettings,
        planner: str = "vpmpcc", smooth: float | None = None,
    ) -> CarRun:
        """Start a car run in ``out_dir``.

        Parameters
        ----------
        out_dir
            New run directory (created; it must not hold a run).
        track
            Track file or built-in name.
        settings
            The run's settings; it must not list further plants or tracks (the car is one plant
            on one track).
        planner
            ``"vpmpcc"`` or ``"mpcc"``.
        smooth
            Smoothing tolerance of the track [m] (see :func:`~vpbo.track.load_track`).

        Raises
        ------
        ConfigError
            Settings with further plants or tracks.
        LogError
            ``out_dir`` holds a run already.
        """
        if settings.plants or settings.tracks:
            raise ConfigError("a car run scores one car on one track: remove plants and tracks from the settings")
        out = Path(out_dir)
        if (out / LOG_NAME).exists() or (out / CAR_NAME).exists():
            raise LogError(f"{out}: holds a run already; ask without --track, --config, --planner or --seed")
        spec = str(Path(track).resolve()) if Path(track).is_file() else track
        setup = make_setup(load_track(spec, smooth=smooth), planner, settings.vehicle, options=settings.setup)
        with TuningStudy(setup, settings, out):
            pass
        atomic_write_text(out / CAR_NAME, json.dumps({"track": spec, "smooth": smooth}, indent=2) + "\n")
        atomic_write_text(out / PROPOSALS_NAME, json.dumps({"asked": 0, "outstanding": {}}, indent=2) + "\n")
        return cls(out)

    # -- proposals --------------------------------------------------------

    def _proposals(self) -> dict[str, Any]:
        data = _read_json(self.out_dir / PROPOSALS_NAME, "the run's proposals are missing")
        if not (isinstance(data, dict) and isinstance(data.get("asked"), int)
                and isinstance(data.get("outstanding"), dict)):
            raise LogError(f"{self.out_dir / PROPOSALS_NAME}: not a valid proposals file")
        return data

    def _proposal(self, pid: str, entry: dict[str, Any]) -> Proposal:
        return Proposal(pid, int(entry["asked"]), tuple(float(v) for v in entry["x"]),
                        self.out_dir / PROPOSALS_DIR / f"{pid}.json")

    @property
    def outstanding(self) -> tuple[Proposal, ...]:
        """The proposals not yet told, in proposal order."""
        data = self._proposals()["outstanding"]
        return tuple(sorted((self._proposal(k, v) for k, v in data.items()), key=lambda p: p.asked))

    def _open(self) -> tuple[TuningStudy, dict[str, Any], dict[str, Trial]]:
        """The study (holding the log's lock), the proposals read under that lock, and
        its pending trials by proposal id."""
        study = TuningStudy(self.setup, self.settings, self.out_dir, resume=True)
        try:
            data = self._proposals()
            trials = {pid: study.optimizer.add_pending(np.array(entry["x"], dtype=float))
                      for pid, entry in data["outstanding"].items()}
        except BaseException:
            study.close()
            raise
        return study, data, trials

    def _check_outstanding(self, pid: str, data: dict[str, Any]) -> None:
        if pid not in data["outstanding"]:
            told = pid.isdigit() and 0 < int(pid) <= data["asked"]
            waiting = ", ".join(sorted(data["outstanding"])) or "none"
            raise LogError(f"{self.out_dir}: proposal {pid!r} {'was told already' if told else 'does not exist'} "
                           f"(outstanding: {waiting})")

    def ask(self, n: int = 1) -> list[Proposal]:
        """Propose ``n`` θ and write their params files.

        Parameters
        ----------
        n
            Number of proposals [-], >= 1.

        Returns
        -------
        list of Proposal
        """
        check_value(n, Integer(1), "the number of proposals")
        out: list[Proposal] = []
        study, data, _ = self._open()
        with study:
            asked = max(data["asked"], max((r.asked for r in study.history), default=0))
            for _ in range(n):
                (trial,) = study.optimizer.ask(1)
                x = trial.x
                asked += 1
                pid = f"{asked:04d}"
                theta = self.problem.theta(x)
                path = self.out_dir / PROPOSALS_DIR / f"{pid}.json"
                path.parent.mkdir(exist_ok=True)
                ParamsFile(planner=self.planner, theta=theta, track=self.setup.track.name, info={
                    "source": "vpbo ask", "id": pid, "run": str(self.out_dir.resolve()),
                    "proposed": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                }).save(path)
                data["outstanding"][pid] = {"asked": asked, "x": [float(v) for v in x]}
                data["asked"] = asked
                out.append(Proposal(pid, asked, tuple(float(v) for v in x), path))
            atomic_write_text(self.out_dir / PROPOSALS_NAME, json.dumps(data, indent=2) + "\n")
        return out

    def tell(self, pid: str, lap_log: str | os.PathLike[str] | None = None,
             failed: str | None = None) -> EvaluationRecord:
        """Score the log of a proposal driven on the car and append it to the run's log.

        Parameters
        ----------
        pid
            The proposal's id.
        lap_log
            The car's log (format in :mod:`vpbo.tuning.laplog`), or ``None`` with ``failed``.
        failed
            Why the run failed, or ``None``.

        Returns
        -------
        EvaluationRecord

        Raises
        ------
        LogError
            An unknown id, or a bad log; nothing in the run directory is changed then.
        """
        self._check_outstanding(pid, self._proposals())
        log = read_lap_log(lap_log) if lap_log is not None else None
        outcome = score_lap_log(self.problem, log, failed)
        study, data, trials = self._open()
        with study:
            self._check_outstanding(pid, data)  # told meanwhile by another process?
            entry = data["outstanding"][pid]
            record = study.record_outcome(int(entry["asked"]), trials[pid], outcome)
            del data["outstanding"][pid]
            atomic_write_text(self.out_dir / PROPOSALS_NAME, json.dumps(data, indent=2) + "\n")
            study.write_summary()
        return record

    def result(self) -> TuningResult:
        """The run so far (history, best, summary)."""
        with TuningStudy(self.setup, self.settings, self.out_dir, resume=True) as study:
            return study.result()
