"""Tests of the vehicle parameters and the kinematic model of eq. (1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vpbo.errors import ConfigError
from vpbo.vehicle import G, VehicleParams


def test_preset_is_the_default_and_matches_the_literature_blend() -> None:
    vp = VehicleParams.preset("f1tenth")
    assert vp == VehicleParams() == VehicleParams.f1tenth()
    assert "f1tenth" in VehicleParams.preset_names()
    assert vp.wheelbase == pytest.approx(0.32)
    # DESIGN.md: axle stiffness about 135 / 209 N/rad with D = mu = 0.9.
    c_f, c_r = vp.cornering_stiffness()
    fz = vp.mass * G / 2.0
    assert c_f == pytest.approx(5.5 * 1.5 * 0.9 * fz) == pytest.approx(134.75, abs=0.01)
    assert c_r == pytest.approx(8.0 * 1.6 * 0.9 * fz) == pytest.approx(209.07, abs=0.01)
    assert vp.a_lat_max == pytest.approx(0.9 * G)


def test_unknown_preset() -> None:
    with pytest.raises(ConfigError, match="unknown vehicle preset 'kart'"):
        VehicleParams.preset("kart")


def test_drive_limit_falls_linearly_with_speed() -> None:
    vp = VehicleParams()
    assert vp.drive_accel_limit(0.0) == pytest.approx(9.0)
    # about 1.3 m/s^2 at 15 m/s (DESIGN.md), 9 (1 - 15 / 17.6)
    assert vp.drive_accel_limit(15.0) == pytest.approx(9.0 * (1.0 - 15.0 / 17.6))
    assert vp.drive_accel_limit(20.0) == 0.0
    v = np.array([[0.0, 8.8], [17.6, 30.0]])
    assert np.allclose(vp.drive_accel_limit(v), [[9.0, 4.5], [0.0, 0.0]])


def test_understeer_gradient_by_hand() -> None:
    vp = VehicleParams()
    c_f = vp.b_f * vp.c_f * vp.mu * vp.d_f * vp.mass * G * vp.l_r / vp.wheelbase
    c_r = vp.b_r * vp.c_r * vp.mu * vp.d_r * vp.mass * G * vp.l_f / vp.wheelbase
    k = vp.mass / vp.wheelbase * (vp.l_r / c_f - vp.l_f / c_r)
    assert vp.understeer_gradient() == pytest.approx(k, rel=1e-12)
    assert k > 0.0  # the preset understeers mildly


def test_yaml_overrides_on_the_preset(tmp_path: Path) -> None:
    p = tmp_path / "car.yaml"
    p.write_text("mass: 4.2\nmu: 0.7\nd_r: 1.1\n", encoding="utf-8")
    vp = VehicleParams.from_yaml(p)
    assert vp.mass == 4.2 and vp.mu == 0.7 and vp.d_r == 1.1
    assert vp.l_f == VehicleParams().l_f
    assert VehicleParams.load(p) == vp
    assert VehicleParams.load("f1tenth") == VehicleParams()
    empty = tmp_path / "empty.yaml"
    empty.write_text("", encoding="utf-8")
    assert VehicleParams.from_yaml(empty) == VehicleParams()


@pytest.mark.parametrize(
    ("text", "key", "what"),
    [
        ("masss: 3.0\n", "masss", "unknown key"),
        ("mass: -3.0\n", "mass", "must be a number in (0, 5000], got -3.0"),
        ("mass: 1.0e+308\n", "mass", "must be a number in (0, 5000], got 1e+308"),
        ("mass: heavy\n", "mass", "expected a number"),
        ("mu: .nan\n", "mu", "finite"),
        ("drag: -0.1\n", "drag", "must be a number in [0, 10], got -0.1"),
        ("e_f: 1.5\n", "e_f", "must be a number in [-10, 1], got 1.5"),
        ("steer_max: 2.0\n", "steer_max", "must be a number in (0, 1.5708), got 2.0"),
        ("h_cg: 0.5\n", "h_cg", "lift"),
        ("inertia_z: true\n", "inertia_z", "expected a number"),
    ],
)
def test_bad_yaml_names_file_and_key(tmp_path: Path, text: str, key: str, what: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        VehicleParams.from_yaml(p)
    msg = str(info.value)
    assert str(p) in msg
    assert key in msg
    assert what in msg


def test_bad_yaml_structure(tmp_path: Path) -> None:
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="expected a mapping"):
        VehicleParams.from_yaml(p)
    p.write_text("mass: [1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid YAML"):
        VehicleParams.from_yaml(p)
    with pytest.raises(ConfigError, match="file not found"):
        VehicleParams.from_yaml(tmp_path / "missing.yaml")


def test_direct_construction_validates() -> None:
    with pytest.raises(ConfigError, match="mass"):
        VehicleParams(mass=0.0)
    with pytest.raises(ConfigError, match="steer_time_constant"):
        VehicleParams(steer_time_constant=-0.1)


def test_steady_state_steer_offset_is_linear_near_zero_and_inverts_the_tyres() -> None:
    """Small a_y: K a_y; large a_y: the slip angles reproduce the axle forces."""
    vp = VehicleParams()
    k = vp.understeer_gradient()
    assert float(vp.steady_state_steer_offset(0.01)) == pytest.approx(k * 0.01, rel=1e-3)
    assert float(vp.steady_state_steer_offset(-0.01)) == pytest.approx(-k * 0.01, rel=1e-3)
    # Forward: slip angles -> normalised axle forces; both axles must carry a_y / (mu g).
    a_y = 7.0
    y = a_y / (vp.mu * vp.d_f * 9.81)

    def inverse(b: float, c: float, e: float) -> float:
        lo, hi = 0.0, 0.3
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            z = b * mid
            lo, hi = (mid, hi) if np.sin(c * np.arctan(z - e * (z - np.arctan(z)))) < y else (lo, mid)
        return 0.5 * (lo + hi)

    expected = inverse(vp.b_f, vp.c_f, vp.e_f) - inverse(vp.b_r, vp.c_r, vp.e_r)
    assert float(vp.steady_state_steer_offset(a_y)) == pytest.approx(expected, abs=1e-9)
    assert expected > k * a_y  # the tyres saturate: more than the linear correction
    curve = vp.understeer_curve(points=10)
    assert curve[0] == (0.0, 0.0) and len(curve) == 10
    assert all(b[0] > a[0] and b[1] > a[1] for a, b in zip(curve, curve[1:]))


def test_stable_braking_limit_by_hand() -> None:
    """A linear-tyre car with l_f = l_r = 0.16 m, h = 0.074 m, c_sf 4 and c_sr 5 per unit load.

    Braking at b moves load forward: per unit mass times the wheelbase the axles carry
    A = g l_r + b h and B = g l_f - b h. At high speed the determinant of the lateral dynamics stays
    positive while k_f l_f A < k_r l_r B, i.e. 4 (1.5696 + 0.074 b) < 5 (1.5696 - 0.074 b), so
    b < 1.5696 / 0.666 = 2.3568 m/s^2.
    """
    car = VehicleParams(l_f=0.16, l_r=0.16, h_cg=0.074, mu=1.0, tyre_model="linear", c_sf=4.0, c_sr=5.0,
                        brake_max=8.0, stable_braking=True)
    assert car.brake_limit(1e4) == pytest.approx(G * 0.16 / 0.666, rel=1e-6)
    assert G * 0.16 / 0.666 == pytest.approx(2.3568, abs=1e-4)
    l = 0.32
    for v in (6.0, 8.0, 12.0):
        b = car.brake_limit(v)
        a, bb = G * 0.16 + b * 0.074, G * 0.16 - b * 0.074
        det = 4.0 * 5.0 * l * a * bb / v**2 - 4.0 * 0.16 * a + 5.0 * 0.16 * bb
        assert 0.0 < b < 8.0 and det == pytest.approx(0.0, abs=1e-9), (v, b, det)
    limits = [car.brake_limit(v) for v in (2.0, 4.0, 6.0, 8.0, 10.0, 14.0)]
    assert limits[0] == 8.0 and all(x >= y for x, y in zip(limits, limits[1:], strict=False))
    # off (the default), or not moving: brake_max
    assert VehicleParams().brake_limit(14.0) == VehicleParams().brake_max
    assert car.brake_limit(0.0) == 8.0
    # the gym's car: 1.6 m/s^2 at most at high speed (its rear stiffness per load is only 16 % above the front's)
    gym = VehicleParams.preset("f1tenth_gym")
    assert gym.stable_braking and 1.55 < gym.brake_limit(1e4) < 1.62
    assert gym.brake_limit(10.0) == pytest.approx(3.39, abs=0.01)


def test_the_velocity_profile_brakes_within_the_stable_limit() -> None:
    """A 60 m straight into a tight bend: braking stays within brake_limit(v) at every node."""
    from vpbo.raceline.velocity import velocity_profile

    s = np.linspace(0.0, 60.0, 601)
    kappa = np.where(s > 55.0, 1.0, 0.0)
    base = VehicleParams.preset("f1tenth_gym")
    free = base.with_overrides(stable_braking=False)
    v, ax = velocity_profile(s, kappa, base, closed=False, v_start=12.0)
    v_free, ax_free = velocity_profile(s, kappa, free, closed=False, v_start=12.0)
    braking = ax < 0.0
    assert braking.any()
    limit = np.array([base.brake_limit(x) for x in v])
    # the segment's deceleration within the limit at its start (the drag is 0 for this car)
    assert np.all(-ax[braking] <= limit[braking] * (1.0 + 1e-6) + 1e-9)
    # without it the same car brakes at up to brake_max from any speed, later and harder; with it at
    # no more than 4.35 m/s^2 above 8 m/s (brake_max again below about 4.5 m/s)
    assert (-ax_free[v_free > 8.0]).max() > 9.0 and (-ax[v > 8.0]).max() < 4.36
    assert np.all(v <= v_free + 1e-9)
