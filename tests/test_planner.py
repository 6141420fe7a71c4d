"""The VPMPCC / MPCC planner: generated code, cache, solvers, runtime behaviour."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import stat
import warnings

import numpy as np
import pytest

from vpbo.control import Observation
from vpbo.errors import ParamsError
from vpbo.planner import PlannerSpec, Theta, build_planner, codegen, kinematic, mpcc
from vpbo.planner.hpipm import HpipmSettings
from vpbo.planner.ocp import GLOBAL, STAGE, build_stage_functions
from vpbo.planner.solver import IpoptSolver, QpSolver, SolveResult
from vpbo.raceline import compute_raceline
from vpbo.track import Track, load_track
from vpbo.vehicle import VehicleParams

RADIUS = 5.0


def _q(lay, **over: float) -> np.ndarray:
    values = dict(q_v=0.3, gamma=6, q_con=3.9, q_lag=1, q_dv=19, q_ddelta=28, q_dvp=15.7, t_s=0.1,
                  wheelbase=0.32, v_max=15, e_con_max=0.5, e_lag_max=0.5, a_y_max=7.0, slack_lin=100,
                  slack_quad=1000, dsteer_max=0.32, dv_up=0.9, dv_down=0.8, reg=1e-6, slip_gain=0.0,
                  bound_lin=0.0)
    values.update(over)
    return GLOBAL.pack(values)


def _circle_problem(lay, n: int, v0: float = 4.0):
    """A guess and references on a circle of radius RADIUS (x0 on the circle)."""
    s = np.arange(n + 1) * v0 * 0.1
    ang = s / RADIUS
    X = np.zeros((lay.nx, n + 1))
    X[0], X[1], X[2], X[3] = RADIUS * np.sin(ang), RADIUS - RADIUS * np.cos(ang), ang, s
    X[4] = v0
    X[5] = np.arctan(0.32 / RADIUS)
    if lay.vp:
        X[6] = v0
    U = np.zeros((lay.nu, n))
    U[0], U[1] = v0, np.arctan(0.32 / RADIUS)
    if lay.vp:
        U[2] = v0
    P = np.zeros((lay.np_stage, n + 1))
    P[STAGE.ref_x], P[STAGE.ref_y], P[STAGE.tan_x], P[STAGE.tan_y] = X[0], X[1], np.cos(ang), np.sin(ang)
    P[STAGE.ref_s], P[STAGE.v_rvp], P[STAGE.corr_lo], P[STAGE.corr_hi] = s, 6.0, -0.3, 0.3
    P[STAGE.du_scale], P[STAGE.dsteer_scale] = 1.0, 1.0
    # track boundary, grip limits: inactive
    P[STAGE.bound_lo], P[STAGE.bound_hi], P[STAGE.ay_lim], P[STAGE.dv_lo] = -1e3, 1e3, 1e3, 1e3
    return X[:, 0].copy(), X, U, P


@pytest.fixture(scope="module")
def compiled() -> codegen.StageFunctions:
    return codegen.load_stage_functions("vpmpcc", True)


@pytest.mark.codegen
def test_generated_code_matches_casadi(compiled: codegen.StageFunctions) -> None:
    assert compiled.compiled
    stage, terminal, lay = build_stage_functions("vpmpcc", True)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u = rng.normal(size=lay.nx), rng.normal(size=lay.nu) * 0.3
        p, q = rng.normal(size=lay.np_stage), np.abs(rng.normal(size=lay.nq)) + 0.1
        a = np.asarray(compiled.stage(x, u, p, q)).ravel()
        b = np.asarray(stage(x, u, p, q)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        a = np.asarray(compiled.terminal(x, p, q)).ravel()
        b = np.asarray(terminal(x, p, q)).ravel()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.codegen
def test_cache_hit_permissions_and_corrupt_entry_rebuilt(tmp_path) -> None:
    first = codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert first.compiled and first.compile_time > 0
    assert stat.S_IMODE(os.stat(tmp_path / "cache").st_mode) == 0o700
    again = codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert again.compile_time == 0.0 and again.path == first.path
    with open(first.path, "ab") as fh:
        fh.write(b"tampered")
    rebuilt = codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert rebuilt.compile_time > 0
    manifest = (first.path.parent / codegen.MANIFEST).read_text()
    assert codegen._sha256(rebuilt.path, codegen._checksum_key(tmp_path / "cache")) in manifest


def test_missing_compiler_warns_and_runs_uncompiled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    with pytest.warns(codegen.CompilerMissingWarning, match="no C compiler"):
        funcs = codegen.load_stage_functions("vpmpcc", True)
    assert not funcs.compiled
    lay = funcs.layout
    x0, X, U, P = _circle_problem(lay, 10)
    res = QpSolver(funcs, 10, _bounds(lay)).solve(x0, X, U, P, _q(lay))
    assert res.success


def _bounds(lay):
    inf = np.inf
    if lay.vp:
        return np.array([0, -0.4, 0, 0, 0, 0.0]), np.array([15, 0.4, 15, inf, inf, inf])
    return np.array([0, -0.4, 0, 0, 0.0]), np.array([15, 0.4, inf, inf, inf])


@pytest.mark.parametrize("formulation", ["vpmpcc", "mpcc"])
def test_converged_sqp_equals_ipopt(formulation: str) -> None:
    funcs = codegen.load_stage_functions(formulation, True, compile=False)
    lay, n = funcs.layout, 15
    x0, X, U, P = _circle_problem(lay, n)
    q = _q(lay)
    sqp = QpSolver(funcs, n, _bounds(lay), max_iter=50, tol=1e-9).solve(x0, X, U, P, q)
    ref = IpoptSolver(formulation, True, n, _bounds(lay)).solve(x0, X, U, P, q)
    assert sqp.success and ref.success
    np.testing.assert_allclose(sqp.U[: lay.n_in], ref.U[: lay.n_in], atol=1e-4)
    np.testing.assert_allclose(sqp.X, ref.X, atol=1e-4)


def test_circle_plan_steers_at_kinematic_angle() -> None:
    """On a circle of radius R the planned steering is atan(L / R).

    Tolerance: 7 % on the mean over the middle stages, 12 % per stage, since
    the reference is linearised at the guess's arc lengths, not the plan's.
    """
    funcs = codegen.load_stage_functions("vpmpcc", True, compile=False)
    lay, n = funcs.layout, 20
    x0, X, U, P = _circle_problem(lay, n)
    res = QpSolver(funcs, n, _bounds(lay), max_iter=30).solve(x0, X, U, P, _q(lay))
    expected = np.arctan(0.32 / RADIUS)
    assert abs(np.mean(res.U[1, 3:15]) - expected) < 0.07 * expected
    assert np.all(np.abs(res.U[1, 3:15] - expected) < 0.12 * expected)
    assert np.all(res.U[0] <= 15.0 + 1e-6) and np.all(res.U[3:] >= -1e-6)


def test_friction_limit_caps_planned_lateral_acceleration() -> None:
    funcs = codegen.load_stage_functions("vpmpcc", True, compile=False)
    lay, n = funcs.layout, 20
    x0, X, U, P = _circle_problem(lay, n, v0=6.0)
    q = _q(lay, q_v=0.0, gamma=10.0, a_y_max=4.0, dv_up=5.0)
    res = QpSolver(funcs, n, _bounds(lay), max_iter=40).solve(x0, X, U, P, q)
    a_y = res.U[0] ** 2 * np.tan(res.U[1]) / 0.32
    assert np.max(np.abs(a_y)) < 4.0 * 1.05


@pytest.fixture(scope="module")
def oval_setup():
    track = load_track("oval")
    return track, compute_raceline(track, VehicleParams(), friction_scale=0.85, margin=0.3)


def test_new_theta_never_rebuilds_same_horizon(oval_setup) -> None:
    _, ref = oval_setup
    planner = build_planner(ref, Theta(N_p=12), PlannerSpec(), compile=False)
    solver = planner._solver
    planner.set_theta(Theta(N_p=12, q_con=8.0, xi=0.2))
    assert planner._solver is solver
    planner.set_theta(Theta(N_p=14))
    assert planner._solver is not solver and planner.horizon == 14


def test_failed_solves_fall_back_then_brake(oval_setup, monkeypatch: pytest.MonkeyPatch) -> None:
    _, ref = oval_setup
    spec = PlannerSpec().replace(max_failures=3)
    planner = build_planner(ref, Theta(N_p=12), spec, compile=False)
    p = ref.curve.position(0.0)
    obs = Observation(t=0.0, x=float(p[0]), y=float(p[1]), psi=float(ref.curve.heading(0.0)), vx=4.0)
    planner.reset(obs)
    good = planner.step(obs)
    assert not good.fallback and np.isfinite(good.command.v)
    nan_result = SolveResult(np.full((7, 13), np.nan), np.full((5, 12), np.nan), np.nan, False, "nan", 1, 0.0)
    monkeypatch.setattr(planner._solver, "solve", lambda *a: nan_result)
    outs = [planner.step(obs) for _ in range(4)]
    assert all(o.fallback for o in outs)
    assert all(np.isfinite(o.command.v) and np.isfinite(o.command.delta) for o in outs)
    assert outs[-1].command.v == pytest.approx(spec.brake_speed_factor * 4.0)
    assert planner.stats.failures == 4 and planner.stats.max_consecutive_failures == 4


def test_theta_validation() -> None:
    with pytest.raises(ParamsError, match="N_p"):
        Theta(N_p=1)
    with pytest.raises(ParamsError, match="xi"):
        Theta(xi=1.5)
    with pytest.raises(ParamsError, match="unknown parameter"):
        Theta.from_dict({**Theta().to_dict(), "foo": 1})
    with pytest.raises(ParamsError, match="missing parameter"):
        Theta.from_dict({k: v for k, v in Theta().to_dict().items() if k != "gamma"})


def test_closed_loop_oval_two_laps_clean(oval_setup) -> None:
    from vpbo.planner.theta import default_params
    from vpbo.race import RaceConfig, make_controller, make_setup, run_race

    track, _ = oval_setup
    setup = make_setup(track, "vpmpcc")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        planner = make_controller(setup, default_params("vpmpcc").theta)
    log = run_race(planner, setup.make_simulator(), track, setup.reference, RaceConfig(laps=2))
    assert log.completed_laps == 2, log.event
    s = log.summary()
    assert s["fallbacks"] == 0
    assert s["mean_lap_time"] > setup.limits.lap_time
    # the profile's parts are disjoint pieces of the tick: together no longer than the mean tick
    prof = planner.profile
    assert list(prof) == list(mpcc.PROFILE_PARTS)
    assert all(np.isfinite(v) and v >= 0.0 for v in prof.values()), prof
    assert prof["hpipm"] > 0.0 and prof["stage_functions"] > 0.0
    ticks = log.samples[:, 12]
    mean_tick_ms = float(np.nanmean(ticks)) * 1e3
    assert sum(v for k, v in prof.items() if k != "logging") <= 1.02 * mean_tick_ms + 0.01


def test_stage_params_are_the_references_at_the_guess(oval_setup) -> None:
    """The batched per-stage references equal the reference line's own queries, stage by stage."""
    _, ref = oval_setup
    spec = PlannerSpec()
    planner = build_planner(ref, Theta(N_p=12, xi=0.3), spec, compile=False)
    s = np.linspace(-3.0, ref.curve.length + 5.0, 13)
    U = np.zeros((planner._lay.nu, 12))
    U[0], U[1] = 5.0, 0.1
    P = planner._stage_params(s, U, 5.0)
    np.testing.assert_array_equal(P[STAGE.span("ref_x", "ref_y")], ref.curve.position(s).T)
    np.testing.assert_array_equal(P[STAGE.span("tan_x", "tan_y")], ref.curve.tangent(s).T)
    np.testing.assert_array_equal(P[STAGE.ref_s], s)
    np.testing.assert_array_equal(P[STAGE.v_rvp], ref.speed(s))
    d_left, d_right = ref.corridor(s)
    half = 0.5 * spec.car.car_width
    factor = 0.3 if spec.cost.corridor_mode == "scale" else 0.7
    np.testing.assert_allclose(P[STAGE.corr_hi], factor * np.maximum(d_left - half, 0.02), rtol=1e-15)
    np.testing.assert_allclose(P[STAGE.corr_lo], -factor * np.maximum(d_right - half, 0.02), rtol=1e-15)
    assert np.isfinite(P).all()


def test_seam_continuity_of_track_is_irrelevant_for_s(oval_setup) -> None:
    """The planner's arc length stays unwrapped across the start/finish seam."""
    from vpbo.planner.mpcc import local_projection

    _, ref = oval_setup
    L = ref.length
    p = ref.curve.position(0.2)
    s = local_projection(ref.curve, np.asarray(p), L - 0.1)
    assert s == pytest.approx(L + 0.2, abs=1e-3)


def test_track_circle_fixture_is_valid() -> None:
    ang = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    track = Track.from_arrays("circle", np.c_[8 * np.cos(ang), 8 * np.sin(ang)], 1.0, 1.0)
    assert track.length == pytest.approx(2 * np.pi * 8, rel=1e-3)


# ------------------------------------------------------------ direct HPIPM loop
TIGHT = HpipmSettings(mode="robust", iter_max=200, tol_stat=1e-11, tol_eq=1e-11, tol_ineq=1e-11, tol_comp=1e-11)


def _perturbed_problems(lay, n: int, count: int):
    """Circle problems with the guess, the RVP and the corridor perturbed (seeded)."""
    rng = np.random.default_rng(3)
    for _ in range(count):
        x0, X, U, P = _circle_problem(lay, n, v0=float(rng.uniform(3.0, 7.0)))
        X = X + rng.normal(scale=0.02, size=X.shape)
        U = U + rng.normal(scale=0.02, size=U.shape)
        U[lay.n_in:] = np.abs(U[lay.n_in:])
        P[STAGE.v_rvp] = rng.uniform(4.0, 9.0, size=n + 1)
        P[STAGE.corr_lo], P[STAGE.corr_hi] = -rng.uniform(0.1, 0.4, n + 1), rng.uniform(0.1, 0.4, n + 1)
        yield X[:, 0].copy(), X, U, P


@pytest.mark.codegen
@pytest.mark.parametrize("formulation", ["vpmpcc", "mpcc"])
@pytest.mark.parametrize("max_iter", [1, 30])
def test_direct_qp_loop_equals_casadi_interface(formulation: str, max_iter: int) -> None:
    """The compiled QP loop and CasADi's HPIPM interface solve the same QP.

    In HPIPM's robust mode with every residual tolerance at 1e-11 both reach the QP's
    solution; the plans agree to 1e-6 and the model costs to 1e-7 (relative). With the
    planner's own settings (speed_abs mode, complementarity 1e-5) both succeed on the
    same problems.
    """
    funcs = codegen.load_stage_functions(formulation, True)
    assert funcs.direct_qp
    lay, n = funcs.layout, 20
    q = _q(lay)
    direct = QpSolver(funcs, n, _bounds(lay), max_iter=max_iter, tol=1e-9, hpipm=TIGHT)
    casadi = QpSolver(funcs, n, _bounds(lay), max_iter=max_iter, tol=1e-9, interface="casadi", hpipm=TIGHT)
    assert (direct.interface, casadi.interface) == ("direct", "casadi")
    for x0, X, U, P in _perturbed_problems(lay, n, 4):
        a, b = direct.solve(x0, X, U, P, q), casadi.solve(x0, X, U, P, q)
        assert a.success and b.success
        np.testing.assert_allclose(a.X, b.X, atol=1e-6)
        np.testing.assert_allclose(a.U, b.U, atol=1e-6)
        assert a.cost == pytest.approx(b.cost, rel=1e-7, abs=1e-9)
        np.testing.assert_array_equal(X[:, 0], x0)  # the guess is not modified
    default = QpSolver(funcs, n, _bounds(lay), max_iter=max_iter)
    reference = QpSolver(funcs, n, _bounds(lay), max_iter=max_iter, interface="casadi")
    for x0, X, U, P in _perturbed_problems(lay, n, 4):
        assert default.solve(x0, X, U, P, q).success and reference.solve(x0, X, U, P, q).success


@pytest.mark.codegen
def test_direct_qp_without_x0_variable_equals_casadi_interface_dynamic() -> None:
    """The direct loop's QP has no states at stage 0 (x_0 = x0 folded into the first stage), CasADi's
    interface keeps x_0 as a variable boxed at x0: with the dynamic model (11 states, 6 inputs) and
    HPIPM's robust mode at 1e-11 both reach the same QP solution, plans within 1e-6 and model costs
    within 1e-7 (relative), and x_0 of the plan is x0 exactly. With the planner's settings both succeed
    and their first inputs agree within 1e-3 (the interior point stops at complementarity 1e-5)."""
    from vpbo.planner import dynamics

    funcs = codegen.load_stage_functions("vpmpcc", True, model="dynamic")
    assert funcs.direct_qp and funcs.layout.dynamic
    lay, n = funcs.layout, 20
    q = np.concatenate([_q(lay), dynamics.dynamic_params(VehicleParams())])
    base = 4 + lay.n_in
    direct = QpSolver(funcs, n, _bounds(lay), max_iter=1, hpipm=TIGHT)
    casadi = QpSolver(funcs, n, _bounds(lay), max_iter=1, interface="casadi", hpipm=TIGHT)
    default = QpSolver(funcs, n, _bounds(lay))
    reference = QpSolver(funcs, n, _bounds(lay), interface="casadi")
    for x0, X, U, P in _perturbed_problems(lay, n, 3):
        X[base] += U[0, 0]  # v_x, yaw rate and steering of a steady circle
        X[base + 2] += U[0, 0] / RADIUS
        X[base + 3] += U[1, 0]
        x0 = X[:, 0].copy()
        a, b = direct.solve(x0, X, U, P, q), casadi.solve(x0, X, U, P, q)
        assert a.success and b.success
        np.testing.assert_array_equal(a.X[:, 0], x0)
        np.testing.assert_allclose(a.X, b.X, atol=1e-6)
        np.testing.assert_allclose(a.U, b.U, atol=1e-6)
        assert a.cost == pytest.approx(b.cost, rel=1e-7, abs=1e-9)
        c, d = default.solve(x0, X, U, P, q), reference.solve(x0, X, U, P, q)
        assert c.success and d.success
        np.testing.assert_allclose(c.U[:, 0], d.U[:, 0], atol=1e-3)


@pytest.mark.codegen
def test_direct_sqp_equals_ipopt() -> None:
    funcs = codegen.load_stage_functions("vpmpcc", True)
    lay, n = funcs.layout, 15
    x0, X, U, P = _circle_problem(lay, n)
    q = _q(lay)
    sqp = QpSolver(funcs, n, _bounds(lay), max_iter=50, tol=1e-9).solve(x0, X, U, P, q)
    ref = IpoptSolver("vpmpcc", True, n, _bounds(lay)).solve(x0, X, U, P, q)
    assert sqp.success and ref.success
    np.testing.assert_allclose(sqp.X, ref.X, atol=1e-4)
    np.testing.assert_allclose(sqp.U[: lay.n_in], ref.U[: lay.n_in], atol=1e-4)


@pytest.mark.codegen
def test_direct_qp_reports_infeasible_guess_as_failure() -> None:
    """A non-finite guess gives a non-finite QP; the solve fails instead of raising."""
    funcs = codegen.load_stage_functions("vpmpcc", True)
    lay, n = funcs.layout, 10
    x0, X, U, P = _circle_problem(lay, n)
    X[:, 3] = np.nan
    res = QpSolver(funcs, n, _bounds(lay)).solve(x0, X, U, P, _q(lay))
    assert not res.success


def test_no_hpipm_means_casadi_interface(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.setattr(codegen, "hpipm_paths", lambda: None)
    funcs = codegen.load_stage_functions("mpcc", True, root=tmp_path)
    assert funcs.compiled and not funcs.direct_qp
    assert QpSolver(funcs, 8, _bounds(funcs.layout)).interface == "casadi"


@pytest.mark.codegen
def test_direct_loop_build_failure_warns_and_falls_back(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    broken = tmp_path / "broken.c"
    broken.write_text("#error this QP loop does not compile\n")
    monkeypatch.setattr(codegen, "QP_SOURCE", broken)
    with pytest.warns(codegen.DirectQpWarning, match="CasADi's HPIPM interface"):
        funcs = codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert funcs.compiled and not funcs.direct_qp
    lay = funcs.layout
    x0, X, U, P = _circle_problem(lay, 10)
    assert QpSolver(funcs, 10, _bounds(lay)).solve(x0, X, U, P, _q(lay)).success
    markers = list((tmp_path / "cache").glob(codegen.FAILED_PREFIX + "*.txt"))
    assert len(markers) == 1 and "does not compile" in markers[0].read_text()
    # The failure is retried once (it may have been transient), then recorded for this version:
    # the third load goes straight to the fallback, compiling nothing.
    with pytest.warns(codegen.DirectQpWarning, match="delete it to retry"):
        codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert json.loads(markers[0].read_text())["attempts"] == 2
    with pytest.warns(codegen.DirectQpWarning, match="delete it to retry"):
        again = codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    assert again.compile_time == 0.0 and again.path == funcs.path and not again.direct_qp
    # A marker written by another vpbo version is retried: the build runs (and fails) again.
    record = json.loads(markers[0].read_text())
    markers[0].write_text(json.dumps({**record, "vpbo": "0.0.0"}))
    with pytest.warns(codegen.DirectQpWarning, match="compiling the planner failed"):
        codegen.load_stage_functions("mpcc", True, root=tmp_path / "cache")
    record = json.loads(markers[0].read_text())
    assert record["attempts"] == 1 and "does not compile" in record["reason"] and record["vpbo"] != "0.0.0"


def test_qp_interface_is_validated() -> None:
    with pytest.raises(ParamsError, match="qp_interface"):
        PlannerSpec().replace(qp_interface="osqp")
    funcs = codegen.load_stage_functions("mpcc", True, compile=False)
    with pytest.raises(ValueError, match="interface"):
        QpSolver(funcs, 8, _bounds(funcs.layout), interface="osqp")


@pytest.mark.codegen
@pytest.mark.parametrize("row", ["ref_x", "corr_lo"], ids=["reference point", "corridor bound"])
def test_direct_qp_non_finite_data_is_a_failure(row: str) -> None:
    """NaN in a reference or a bound fails the solve with NaN measures.

    Neither is hidden by ``fmax``, and a NaN bound does not pass for a
    converged QP (HPIPM would stop at once and the plan would be the guess).
    """
    funcs = codegen.load_stage_functions("vpmpcc", True)
    lay, n = funcs.layout, 10
    x0, X, U, P = _circle_problem(lay, n)
    P[STAGE.index(row), 4] = np.nan
    qp = QpSolver(funcs, n, _bounds(lay), max_iter=5)
    out = qp.backend.solve(x0, X, U, P, _q(lay), max_iter=5)
    assert np.isnan(out.step) and np.isnan(out.cost) and out.qps == 1
    res = qp.solve(x0, X, U, P, _q(lay))
    assert not res.success and not np.isfinite(res.cost)


@pytest.mark.codegen
def test_direct_qp_recovers_after_a_nan_solve() -> None:
    """A NaN observation fails one solve; the next clean solve on the same solver is unaffected."""
    funcs = codegen.load_stage_functions("vpmpcc", True)
    lay, n = funcs.layout, 10
    x0, X, U, P = _circle_problem(lay, n)
    q = _q(lay)
    qp = QpSolver(funcs, n, _bounds(lay))
    good = qp.solve(x0, X, U, P, q)
    assert good.success
    for bad in range(2):
        x_bad = x0.copy()
        x_bad[bad] = np.nan
        assert not qp.solve(x_bad, X, U, P, q).success
    again = qp.solve(x0, X, U, P, q)
    assert again.success
    np.testing.assert_allclose(again.X, good.X, atol=1e-9)
    np.testing.assert_allclose(again.U, good.U, atol=1e-9)


def test_default_spec_is_the_default_car() -> None:
    """``PlannerSpec()`` holds the default car's numbers: a_y,max = 0.85 μ g = 0.85 · 0.9 · 9.81 m/s²."""
    from vpbo.vehicle import VehicleParams

    kinematic = ("slip", "boundary", "step_regularization", "plant_delay")
    assert PlannerSpec() == PlannerSpec.for_vehicle(VehicleParams(), nonlinear_understeer=False, additions=kinematic)
    assert PlannerSpec().a_y_max == pytest.approx(0.85 * 0.9 * 9.81, rel=1e-3)
    grippier = dataclasses.replace(VehicleParams(), mu=1.0)
    assert PlannerSpec.for_vehicle(grippier).a_y_max == pytest.approx(0.85 * 9.81, rel=1e-3)


# --------------------------------------------------------------------------- eq. (1)


def test_kinematic_euler_step_by_hand() -> None:
    """Eq. (1) over 0.1 s from heading north at 2 m/s, δ = 0.1 rad, L = 0.32 m: x stays, y += 0.2 m,
    φ += 0.2 tan(0.1) / 0.32; a course turned by −c moves the axle along it instead."""
    trig = kinematic.Trig(math.cos, math.sin, math.tan)
    x, y, phi = kinematic.euler_step(1.0, 2.0, math.pi / 2, 2.0, 0.1, 0.1, 0.32, trig)
    assert (x, y) == pytest.approx((1.0, 2.2), abs=1e-15)
    assert phi == pytest.approx(math.pi / 2 + 0.2 * math.tan(0.1) / 0.32, abs=1e-15)
    assert kinematic.lateral_acceleration(2.0, 0.1, 0.32, trig) == pytest.approx(4.0 * math.tan(0.1) / 0.32,
                                                                                   rel=1e-15)
    c = 0.02
    xs, ys, phis = kinematic.euler_step(1.0, 2.0, math.pi / 2, 2.0, 0.1, 0.1, 0.32, trig, math.pi / 2 - c)
    assert (xs, ys) == pytest.approx((1.0 + 0.2 * math.sin(c), 2.0 + 0.2 * math.cos(c)), abs=1e-15)
    assert phis == phi


def test_ocp_stage_dynamics_are_the_kinematic_step() -> None:
    """The OCP's Euler step (CasADi) is eq. (1) with the slip-turned course, evaluated here with math, to 1e-12."""
    stage, _, lay = build_stage_functions("vpmpcc", True)
    rng = np.random.default_rng(5)
    start, rows, _ = lay.offsets()["f"]
    trig = kinematic.Trig(math.cos, math.sin, math.tan)
    k = 0.009
    for _ in range(5):
        x = rng.normal(size=lay.nx)
        u = np.abs(rng.normal(size=lay.nu))
        out = np.asarray(stage(x, u, np.zeros(lay.np_stage), _q(lay, slip_gain=k))).ravel()[start:start + rows]
        course = x[2] - k * u[0] ** 2 * math.tan(u[1]) / 0.32
        expected = kinematic.euler_step(x[0], x[1], x[2], u[0], u[1], 0.1, 0.32, trig, course)
        assert out[:3] == pytest.approx(expected, abs=1e-12)
        assert out[3] == pytest.approx(x[3] + 0.1 * u[2], abs=1e-12)
