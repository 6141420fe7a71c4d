"""What a car's opponent tracker reports of the other cars: pose and speed, with noise and a range.

A car's :class:`OpponentTracker` turns the true states of the other cars at a
control tick into :class:`~vpbo.control.TrackedCar` observations: a car whose
centre of gravity is farther than ``detection_range`` from the observer's is
not reported; the others are reported with independent Gaussian noise of
standard deviation ``noise_pos`` on each coordinate, ``noise_yaw`` on the
yaw and ``noise_speed`` on the speed, drawn from a generator seeded by the
config's ``seed`` and the observer's index (so that a race is repeatable
and the cars' errors are independent).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vpbo._config import Integer, Range, check_fields, checked
from vpbo.control import TrackedCar
from vpbo.sim.simulator import CarState


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the opponent tracker of every car.

    A value outside its range raises :class:`~vpbo.errors.ConfigError`.

    Attributes
    ----------
    noise_pos
        Standard deviation of the noise on each position coordinate [m], >= 0.
    noise_yaw
        Standard deviation of the noise on the yaw [rad], >= 0.
    noise_speed
        Standard deviation of the noise on the speed [m/s], >= 0.
    detection_range
        Largest distance between centres of gravity at which a car is seen
        [m], > 0 (``inf``: every car).
    seed
        Seed of the noise [-], an integer >= 0.
    """

    noise_pos: float = checked(0.0, Range(0.0))
    noise_yaw: float = checked(0.0, Range(0.0))
    noise_speed: float = checked(0.0, Range(0.0))
    detection_range: float = checked(math.inf, Range(0.0, closed="neither", finite=False))
    seed: int = checked(0, Integer(0))

    def __post_init__(self) -> None:
        check_fields(self, what="tracker")


@dataclass(frozen=True)
class SeenCar:
    """The truth about one other car that a tracker observes.

    Attributes
    ----------
    car
        Its index in the race [-].
    state
        Its true state.
    length, width
        Its footprint [m].
    """

    car: int
    state: CarState
    length: float
    width: float


class OpponentTracker:
    """The opponent tracker of one car.

    Parameters
    ----------
    config
        Noise, range and seed.
    observer
        Index of the car that carries it [-] (part of the noise seed).
    """

    def __init__(self, config: TrackerConfig, observer: int) -> None:
        self.config = config
        self.observer = observer
        self._rng = np.random.default_rng([config.seed, observer])

    def observe(self, t: float, own: CarState, others: Sequence[SeenCar]) -> tuple[TrackedCar, ...]:
        """The other cars within range, with noise.

        Parameters
        ----------
        t
            Time of the observation [s].
        own
            The observer's true state (the range is measured from its CG).
        others
            The other cars still racing.

        Returns
        -------
        tuple of TrackedCar
            In the order of ``others``, those within ``detection_range``.
        """
        cfg = self.config
        noisy = cfg.noise_pos > 0.0 or cfg.noise_yaw > 0.0 or cfg.noise_speed > 0.0
        seen: list[TrackedCar] = []
        for other in others:
            st = other.state
            if math.hypot(st.x - own.x, st.y - own.y) > cfg.detection_range:
                continue
            x, y, psi, speed = st.x, st.y, st.psi, st.speed
            if noisy:
                z = self._rng.standard_normal(4)
                x += cfg.noise_pos * float(z[0])
                y += cfg.noise_pos * float(z[1])
                psi += cfg.noise_yaw * float(z[2])
                speed += cfg.noise_speed * float(z[3])
            seen.append(TrackedCar(car=other.car, t=t, x=x, y=y, psi=psi, speed=speed,
                                   length=other.length, width=other.width))
        return tuple(seen)
