"""Identification against a known truth: vpbo's simulator with a perturbed car, and the F1TENTH gym.

    python examples/identify_recovery.py [sim|gym|both]

``sim``: the maneuver set (``vpbo identify --plan``) driven by a car whose mu, tyre B, C, E, steering
lag and latency differ from the ``f1tenth`` preset by 10-30 %, logged with a localization's noise
(2 cm, 1 deg, 0.1 m/s), identified from the preset; prints every parameter against the truth,
the 1 s open-loop prediction error on the held-out windows of the identified, true and base
cars, and the largest error of each axle's force curve over the slip range driven.

``gym``: the same maneuvers driven in the F1TENTH gym (its own default car), identified from the
preset with linear tyres; the gym's source values are printed beside the fit only to check it.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from vpbo.ident import Identification, identify, plan_commands, validate
from vpbo.ident.excitation import excitation, slip_reached
from vpbo.ident.model import Car, lateral_force
from vpbo.ident.plan import drive_in_simulator
from vpbo.vehicle import G, VehicleParams

BASE = VehicleParams()
TRUTH = BASE.with_overrides(mu=BASE.mu * 1.15, b_f=BASE.b_f * 0.85, c_f=BASE.c_f * 1.1, e_f=BASE.e_f * 0.8,
                            b_r=BASE.b_r * 1.2, c_r=BASE.c_r * 0.9, e_r=BASE.e_r * 1.25,
                            steer_time_constant=BASE.steer_time_constant * 1.2)
TRUTH_LATENCY = 0.03
GYM_OVERDRIVE = 0.6
"""The gym's plan asks for at most 0.6 of the base car's grip: its single-track model (small-angle slips, the
drive acceleration along the velocity) parts from vpbo's beyond that, and its tyres never saturate."""


def _table(res: Identification, truth: Car | None) -> None:
    print(f"{'parameter':<22}{'value':>10}{'s.e.':>10}{'truth':>10}{'error':>8}  status")
    for e in res.estimates:
        t = truth.value(e.name) if truth is not None else float("nan")
        err = 100 * (e.value - t) / t if truth is not None and t else float("nan")
        print(f"{e.name:<22}{e.value:10.4f}{e.se:10.4f}{t:10.4f}{err:7.1f}%  {e.status}"
              + (f" ({e.reason})" if e.reason else ""))


def _stages(res: Identification, started: float) -> None:
    evals = sum(n for _, n, _ in res.stages)
    print(f"{len(res.stages)} stages, {evals} evaluations, {time.time() - started:.0f} s")


def sim() -> None:
    log = drive_in_simulator(TRUTH, plan_commands(TRUTH), latency=TRUTH_LATENCY, seed=1)
    started = time.time()
    res = identify([log], BASE, base_latency=0.025)
    _stages(res, started)
    truth = Car(TRUTH, TRUTH_LATENCY)
    _table(res, truth)
    for name, car in (("identified", res.car), ("true", truth), ("base", res.base)):
        v = validate(car, res.data, res.settings)
        print(f"1 s prediction, {name} car: {100 * v.mean_rms:.2f} cm RMS, {100 * v.mean_final:.2f} cm after 1 s "
              f"({v.windows} held-out windows)")
    ex = excitation(res.car, list(res.data), res.states, res.settings.segment_steps, res.settings.dt)
    for axle, word in ((0, "front"), (1, "rear")):
        reach = slip_reached(res.car, ex, axle)
        a = np.linspace(0.0, reach, 200)
        want = lateral_force(truth, a, axle)
        err = np.max(np.abs(lateral_force(res.car, a, axle) - want)) / np.max(np.abs(want))
        print(f"{word} force curve: largest error {100 * err:.2f} % of its peak over |slip| <= {reach:.3f} rad")


def gym() -> None:
    from vpbo.integrations.gym_drive import drive_in_gym, make_open_env

    env = make_open_env()
    log = drive_in_gym(env, plan_commands(BASE, overdrive=GYM_OVERDRIVE), seed=2)
    env.close()
    started = time.time()
    res = identify([log], BASE, tyres="linear")
    _stages(res, started)
    _table(res, None)
    vp = res.car.vehicle
    wheelbase = 0.15875 + 0.17145
    want = (1.0489 * 4.718 * G * 0.17145 / wheelbase, 1.0489 * 5.4562 * G * 0.15875 / wheelbase)
    for (word, got), w in zip((("front", vp.cornering_stiffness()[0]), ("rear", vp.cornering_stiffness()[1])), want,
                              strict=True):
        print(f"{word} cornering stiffness per mass: {got / vp.mass:.2f} 1/(s^2 rad), the gym's {w:.2f} "
              f"({100 * (got / vp.mass - w) / w:+.1f} %)")
    print(f"steering: rate {vp.steer_rate_max:.3f} rad/s (the gym's 3.2), lag {vp.steer_time_constant:.4f} s (0), "
          f"dead time {res.car.latency + vp.steer_delay:.4f} s (0.02)")
    preset = Car(VehicleParams.f1tenth_gym().with_overrides(steer_servo="lag"), 0.0)
    for name, car in (("identified", res.car), ("f1tenth_gym preset", preset), ("base", res.base)):
        v = validate(car, res.data, res.settings)
        print(f"1 s prediction, {name}: {100 * v.mean_rms:.2f} cm RMS ({v.windows} held-out windows)")


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "both"
    if which in ("sim", "both"):
        sim()
    if which in ("gym", "both"):
        gym()
