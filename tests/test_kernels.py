"""Kernels under injected random numbers (blackjax style: known chords, known rejections)."""

import numpy as np
import pytest
import scipy.sparse as sp

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.kernels import ball_walk, coordinate_hit_and_run, hit_and_run, refresh_slack


def box(d=2):
    """The square 0 <= t <= 1 as A t + b >= 0, in CSC parts."""
    A = sp.csc_array(np.vstack([np.eye(d), -np.eye(d)]))
    b = np.concatenate([np.zeros(d), np.ones(d)])
    return A, b


def parts(A):
    return A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data.astype(float)


def test_coordinate_step_lands_on_the_known_chord_point():
    A, b = box()
    t = np.array([0.5, 0.5])
    slack = A @ t + b
    deg = coordinate_hit_and_run(t, slack, *parts(A), np.array([0, 1]), np.array([0.25, 1.0]))
    # chord along e0 is lam in [-0.5, 0.5]: u = 0.25 gives t0 = 0.25; along e1, u = 1 the top face.
    np.testing.assert_allclose(t, [0.25, 1.0])
    np.testing.assert_allclose(slack, A @ t + b)
    assert deg == 0


def test_coordinate_step_touches_only_its_column():
    P = hexagonal_packing(6, overload=10.0)
    A = P.A
    t = P.t0.copy()
    slack = P.slack(t)
    before = slack.copy()
    k = 3 * (P.width - 1) + 2
    coordinate_hit_and_run(t, slack, *parts(A), np.array([k]), np.array([0.9]))
    changed = np.flatnonzero(slack != before)
    column = A.indices[A.indptr[k]:A.indptr[k + 1]]
    assert set(changed) <= set(column) and len(changed) > 0


def test_degenerate_chord_leaves_the_point():
    A = sp.csc_array(np.array([[1.0], [-1.0]]))
    b = np.array([0.0, 0.0])  # 0 <= t <= 0
    t = np.zeros(1)
    slack = A @ t + b  # zero: the point sits on both facets
    deg = coordinate_hit_and_run(t, slack, *parts(A), np.array([0, 0]), np.array([0.3, 0.7]))
    assert deg == 2 and t[0] == 0.0


def test_hit_and_run_step_lands_on_the_known_chord_point():
    A, b = box()
    t = np.array([0.5, 0.5])
    slack = A @ t + b
    work = np.zeros(4)
    # Direction (1, 1) through the centre: chord from (0, 0) to (1, 1).
    deg = hit_and_run(t, slack, *parts(A), np.array([[2.0, 2.0]]), np.array([0.75]), work)
    np.testing.assert_allclose(t, [0.75, 0.75])
    np.testing.assert_allclose(slack, A @ t + b)
    assert deg == 0


def test_ball_walk_rejects_a_move_outside_and_accepts_one_inside():
    A, b = box()
    t = np.array([0.5, 0.5])
    slack = A @ t + b
    work = np.zeros(4)
    acc = ball_walk(t, slack, *parts(A), np.array([[1.0, 0.0]]), np.array([1.0]), 0.8, work)
    assert acc == 0
    np.testing.assert_array_equal(t, [0.5, 0.5])
    # radial u = 0.25 in d = 2 gives length 0.8 * 0.5 = 0.4 along (0, -1).
    acc = ball_walk(t, slack, *parts(A), np.array([[0.0, -3.0]]), np.array([0.25]), 0.8, work)
    assert acc == 1
    np.testing.assert_allclose(t, [0.5, 0.1])
    np.testing.assert_allclose(slack, A @ t + b)


def test_refresh_reports_the_drift_it_removes():
    A, b = box()
    t = np.array([0.5, 0.5])
    slack = A @ t + b
    slack[1] += 1e-9
    drift, violation = refresh_slack(t, slack, *parts(A), b, np.abs(A.data))
    assert drift == pytest.approx(1e-9 / 0.5)
    assert violation == pytest.approx(-0.5 / 1.5)  # row 1 - t0: slack 0.5, scale 1 + 0.5
    np.testing.assert_allclose(slack, A @ t + b)


@pytest.mark.parametrize("method", ["coordinate-hit-and-run", "hit-and-run", "ball-walk"])
@pytest.mark.parametrize("P", [hexagonal_packing(4, overload=100.0), rectangular_packing(4, mu=0.05, overload=3.0)],
                         ids=["hex-F100", "rect-mu0.05"])
def test_no_accepted_point_leaves_the_polytope(method, P):
    """Every point, checked after every sweep, is inside up to 1e-12 of its rows' scale."""
    from mpiforce.chains.samplers import make_sampler
    sampler = make_sampler(method, P)
    state = sampler.init(P.t0, np.random.default_rng(5))
    worst_violation, worst_drift = -np.inf, 0.0
    for _ in range(200):
        sampler.step(state, 1)
        worst_violation = max(worst_violation, P.max_violation(state.t))
        worst_drift = max(worst_drift, np.max(np.abs(state.slack - P.slack(state.t)) / P.row_scale(state.t)))
    assert worst_violation <= 1e-12
    assert worst_drift <= 1e-12


def test_split_kernel_makes_the_same_moves_as_the_plain_one():
    """Positives-first columns and -1/a multipliers: the same chain up to rounding."""
    from mpiforce.chains.samplers import CoordinateHitAndRun
    from mpiforce.kernels.coordinate import coordinate_hit_and_run_split
    P = rectangular_packing(5, mu=0.4, overload=3.0)
    s = CoordinateHitAndRun(P)
    rng = np.random.default_rng(0)
    coords, u = rng.integers(0, P.dim, 200), rng.random(200)  # rounding differences grow along a chain
    t1, t2 = P.t0.copy(), P.t0.copy()
    s1, s2 = P.slack(t1), P.slack(t2)
    coordinate_hit_and_run(t1, s1, *parts(P.A), coords, u)
    coordinate_hit_and_run_split(t2, s2, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv, coords, u)
    np.testing.assert_allclose(t2, t1, rtol=0, atol=1e-12)
    for k in range(P.dim):
        col = s.c_data[s.indptr[k]:s.indptr[k + 1]]
        cut = s.split[k] - s.indptr[k]
        assert np.all(col[:cut] > 0) and np.all(col[cut:] < 0)


@pytest.mark.parametrize("build", [lambda: rectangular_packing(6, mu=0.5, overload=3.0),
                                   lambda: hexagonal_packing(6, overload=10.0)])
def test_compiled_split_kernel_is_bit_for_bit_its_source_run_by_the_interpreter(build):
    """The compiled kernel (its move written out for speed, studies/bench_chord_reduction.py) and its own source
    run step by step in Python take the same steps exactly, reflections included."""
    from mpiforce.chains.samplers import CoordinateHitAndRun
    from mpiforce.kernels.coordinate import coordinate_hit_and_run_split
    P = build()
    s = CoordinateHitAndRun(P)
    rng = np.random.default_rng(5)
    coords, u = np.tile(np.arange(P.dim), 20), rng.random(20 * P.dim)
    runs = []
    for kernel in (coordinate_hit_and_run_split, coordinate_hit_and_run_split.py_func):
        t = P.t0.copy()
        slack = P.slack(t)
        degenerate = kernel(t, slack, s.indptr, s.split, s.c_indices, s.c_data, s.neg_inv, coords, u, 0.95)
        runs.append((t, slack, degenerate))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]
    assert not np.array_equal(runs[0][0], P.t0)


def test_split_kernel_counts_a_degenerate_chord_and_leaves_the_point_as_the_plain_kernel_does():
    """A point pinned between two faces (t >= 0 and t <= 0) has an empty chord: counted, the point stays."""
    from mpiforce.kernels.coordinate import coordinate_hit_and_run_split
    indptr, split, indices = np.array([0, 2, 4]), np.array([1, 3]), np.array([0, 1, 2, 3])
    data = np.array([1.0, -1.0, 1.0, -1.0])                   # t0 >= 0, t0 <= 0; 0 <= t1 <= 1
    coords, u = np.array([0, 1, 0, 1]), np.array([0.3, 0.7, 0.9, 0.2])
    out = []
    for kernel in (coordinate_hit_and_run_split, coordinate_hit_and_run_split.py_func):
        t, slack = np.array([0.0, 0.5]), np.array([0.0, 0.0, 0.5, 0.5])
        out.append((kernel(t, slack, indptr, split, indices, data, -1.0 / data, coords, u, 0.5), t, slack))
    t, slack = np.array([0.0, 0.5]), np.array([0.0, 0.0, 0.5, 0.5])
    plain = coordinate_hit_and_run(t, slack, indptr, indices, data, coords, u, 0.5)
    for degenerate, t_k, slack_k in out:
        assert degenerate == plain == 2
        np.testing.assert_array_equal(t_k, t)
        np.testing.assert_array_equal(slack_k, slack)
    assert t[0] == 0.0 and t[1] != 0.5


def test_overrelaxed_step_reflects_through_the_chord_midpoint_and_is_its_own_inverse():
    A, b = box()
    t = np.array([0.3, 0.5])
    slack = A @ t + b
    # u = 0 < q: reflect.  The chord along e0 is [0, 1]: 0.3 goes to 0.7, and back.
    coordinate_hit_and_run(t, slack, *parts(A), np.array([0]), np.array([0.0]), 0.5)
    np.testing.assert_allclose(t, [0.7, 0.5])
    np.testing.assert_allclose(slack, A @ t + b)
    coordinate_hit_and_run(t, slack, *parts(A), np.array([0]), np.array([0.0]), 0.5)
    np.testing.assert_allclose(t, [0.3, 0.5], atol=1e-15)
    # u >= q: a uniform point, placed by (u - q) / (1 - q): u = 0.75, q = 0.5 is the chord's middle.
    coordinate_hit_and_run(t, slack, *parts(A), np.array([1]), np.array([0.75]), 0.5)
    np.testing.assert_allclose(t, [0.3, 0.5], atol=1e-15)


@pytest.mark.parametrize("build", [lambda: hexagonal_packing(4, overload=8.0),
                                   lambda: rectangular_packing(4, mu=0.6, overload=3.0)])
def test_each_reflection_stays_inside_and_a_second_one_undoes_it(build):
    """At 300 points along a chain, on a random coordinate each: reflect, check, reflect back."""
    from mpiforce.chains import make_sampler
    from mpiforce.kernels import coordinate_hit_and_run_split
    P = build()
    sampler = make_sampler("coordinate-hit-and-run", P, overrelaxation=0.5)
    g = sampler.move(sampler.init(P.t0, np.random.default_rng(0)))
    rng = np.random.default_rng(1)
    t = P.t0.copy()
    slack = P.slack(t)
    moved = 0.0
    for k in rng.integers(0, P.dim, 300):
        before = t.copy()
        step = (t, slack, g.indptr, g.split, g.indices, g.data, g.neg_inv, np.array([k]))
        coordinate_hit_and_run_split(*step, np.zeros(1), g.overrelaxation)  # u = 0 < q: reflect
        assert P.max_violation(t) <= 1e-12
        moved = max(moved, abs(t[k] - before[k]))
        coordinate_hit_and_run_split(*step, np.zeros(1), g.overrelaxation)
        np.testing.assert_allclose(t, before, rtol=0, atol=1e-12 * (1 + np.abs(before).max()))
        coordinate_hit_and_run_split(*step, rng.uniform(0.5, 1.0, 1), g.overrelaxation)  # a uniform step on
    assert moved > 1e-2  # negative control: the reflections did move the point


def test_direction_chords_stay_inside_and_a_second_reflection_undoes_the_first():
    from mpiforce.kernels import direction_chords
    P = rectangular_packing(4, mu=0.6, overload=3.0)
    rng = np.random.default_rng(3)
    U = rng.standard_normal((3, P.dim))
    U /= np.linalg.norm(U, axis=1)[:, None]
    AU = np.ascontiguousarray((P.A @ U.T).T)
    t = P.t0.copy()
    slack = P.slack(t)
    for _ in range(50):
        before = t.copy()
        direction_chords(t, slack, U[:1], AU[:1], np.zeros(1), 0.5)  # reflect along u_0
        assert P.max_violation(t) <= 1e-12 and np.abs(t - before).max() > 0
        direction_chords(t, slack, U[:1], AU[:1], np.zeros(1), 0.5)
        np.testing.assert_allclose(t, before, rtol=0, atol=1e-12)
        direction_chords(t, slack, U, AU, rng.uniform(0.5, 1.0, 3), 0.5)  # uniform points on all three chords
        assert P.max_violation(t) <= 1e-12
    np.testing.assert_allclose(slack, P.slack(t), atol=1e-12)


def test_slow_directions_are_the_slow_mode_of_a_known_process():
    """tICA on an AR(1) pair with one slow and one fast component finds the slow one."""
    from mpiforce.chains.directions import slow_directions
    rng = np.random.default_rng(0)
    n = 4000
    x = np.zeros((n, 2))
    for k in range(1, n):
        x[k] = np.array([0.99, 0.2]) * x[k - 1] + rng.standard_normal(2)
    mix = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2)  # the slow axis is (1, 1)/sqrt(2)
    U = slow_directions(x @ mix.T, lag=10, n_directions=1)
    assert U.shape == (1, 2) and abs(abs(U[0] @ mix[:, 0]) - 1) < 0.05
    assert slow_directions(x[:10], lag=2, n_directions=1).shape == (0, 2)  # too short: none


def test_slow_directions_from_a_pilot_of_too_few_timescales_are_refused():
    """The slow AR(1) mode (timescale 100 steps) is kept from 4,000 steps (40 timescales), refused from 1,000 (10).

    Negative control: with the timescale check off, the 1,000-step pilot gives a direction.
    """
    from mpiforce.chains.directions import MIN_PILOT_TIMESCALES, slow_directions
    assert MIN_PILOT_TIMESCALES == 20
    rng = np.random.default_rng(1)
    n = 4000
    x = np.zeros((n, 2))
    for k in range(1, n):
        x[k] = np.array([0.99, 0.2]) * x[k - 1] + rng.standard_normal(2)
    assert slow_directions(x, lag=10, n_directions=1).shape == (1, 2)
    assert slow_directions(x[:1000], lag=10, n_directions=1).shape == (0, 2)
    assert slow_directions(x[:1000], lag=10, n_directions=1, min_timescales=0).shape == (1, 2)
