"""The compiled RK4 sub-step (vpbo.sim.compiled) gives the Python step's states to the last bit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from helpers_sim import drive, follow_centerline
from vpbo.control import Command
from vpbo.planner.codegen import CompilerMissingWarning
from vpbo.sim import SimConfig, Simulator, compiled
from vpbo.sim import simulator as simulator_module
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

pytestmark = pytest.mark.codegen


def _bits(states) -> list[tuple[str, ...]]:
    return [tuple(float(v).hex() for v in (st.t, st.x, st.y, st.psi, st.vx, st.vy, st.r, st.delta))
            for st in states]


def _pair(vehicle: VehicleParams, config: SimConfig, track=None) -> tuple[Simulator, Simulator]:
    fast, plain = Simulator(vehicle, track, config), Simulator(vehicle, track, config, compiled=False)
    if not fast.compiled:
        pytest.skip("no C compiler: the simulator runs its Python step")
    assert not plain.compiled
    return fast, plain


CASES = [
    ("default", VehicleParams(), SimConfig()),
    ("no load transfer, lower grip", VehicleParams(), SimConfig(load_transfer=False, mu_scale=0.8, mass_scale=1.2)),
    ("gym car (linear tyres, 1/v drive limit, bang-bang servo)", VehicleParams.preset("f1tenth_gym"),
     SimConfig(latency=0.02)),
]


@pytest.mark.parametrize(("name", "vehicle", "config"), CASES, ids=[c[0] for c in CASES])
def test_random_commands_give_the_same_states_to_the_last_bit(name, vehicle, config):
    """From a standing start (the kinematic blend), through hard steering and braking to spins:
    every state of both steps is the same float, and so is the event that ends a run."""
    rng = np.random.default_rng(5)
    for trial in range(6):
        fast, plain = _pair(vehicle, config)
        v0 = float(rng.choice([0.0, 0.5, 4.0]))
        for sim in (fast, plain):
            sim.reset(0.0, 0.0, 0.3 * trial, v0)
        commands = [(float(rng.uniform(0.0, 12.0)), float(rng.uniform(-0.45, 0.45))) for _ in range(150)]
        (a, ev_a), (b, ev_b) = drive(fast, commands), drive(plain, commands)
        assert _bits(a) == _bits(b)
        assert (ev_a is None) == (ev_b is None)
        if ev_a is not None:
            assert ev_a.event == ev_b.event


def test_a_lap_on_a_track_is_the_same_to_the_last_bit():
    """Pure pursuit of four_corners' centerline for 20 s: the same trajectory and track checks."""
    track = load_track("four_corners")
    fast, plain = _pair(VehicleParams(), SimConfig(), track)
    (a, ev_a), (b, ev_b) = follow_centerline(fast, track, 3.0, 20.0), follow_centerline(plain, track, 3.0, 20.0)
    assert ev_a is None and ev_b is None and len(a) == 400
    assert _bits(a) == _bits(b)
    assert fast.track_s == plain.track_s


def test_one_sub_step_is_the_python_step():
    """The bound step of a plant, one call, against one sub-step of the Python simulator."""
    vehicle, config = VehicleParams(), SimConfig()
    fast, plain = _pair(vehicle, config)
    for sim in (fast, plain):
        sim.reset(1.0, -2.0, 0.4, 7.0)
    h = fast.substep
    a = fast.step(Command(9.0, 0.1), h).state
    b = plain.step(Command(9.0, 0.1), h).state
    assert _bits([a]) == _bits([b])


def test_without_a_compiler_the_simulator_warns_and_runs_its_python_step(monkeypatch, tmp_path):
    """No C compiler: the planner's warning, and a simulator that still steps (the Python step)."""
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    monkeypatch.setenv("VPBO_CACHE_DIR", str(tmp_path / "no-compiler"))
    compiled._load.cache_clear()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sim = Simulator(VehicleParams())
        assert any(issubclass(w.category, CompilerMissingWarning) for w in caught)
        assert not sim.compiled
        assert sim.step(Command(3.0, 0.0), 0.05).event is None and sim.state.vx > 0.0
    finally:
        compiled._load.cache_clear()


def test_a_failing_build_falls_back_with_a_warning(monkeypatch, tmp_path):
    """A compiler that fails: a warning naming the build, and the Python step."""
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'broken compiler' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setattr(compiled, "find_compiler", lambda: str(fake))
    monkeypatch.setenv("VPBO_CACHE_DIR", str(tmp_path / "broken"))
    compiled._load.cache_clear()
    try:
        with pytest.warns(CompilerMissingWarning, match="compiled step is not available"):
            assert compiled.load_rk4() is None
    finally:
        compiled._load.cache_clear()


def test_the_simulator_module_loads_the_step_once():
    """Two simulators share one loaded library (per process, cache and compiler)."""
    if simulator_module.load_rk4() is None:
        pytest.skip("no C compiler")
    assert simulator_module.load_rk4() is simulator_module.load_rk4()
