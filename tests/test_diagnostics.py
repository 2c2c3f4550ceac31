"""Diagnostics: Welford R-hat against arviz, tau against known AR(1) chains, target runs."""

import arviz as az
import numpy as np
import pytest

from mpiforce import load_scene, read_result, run_scene
from mpiforce.analysis.convergence import integrated_time, rank_diagnostics
from mpiforce.analysis.diagnostics import split_rhat
from mpiforce.chains import BatchWelford, merge_many
from mpiforce.kernels import Recorder, record_welford

IDENTITY = (np.array([0, 1], np.int64), np.array([0], np.int64), np.array([1.0]), np.array([0.0]))


def welford_of(x, max_batches=8):
    """Feed a 1-d series through the numba recorder (W = t) into a BatchWelford, one value at a time."""
    bw = BatchWelford(1, max_batches)
    trace = np.zeros((1, 1))
    for k, v in enumerate(x):
        b, _ = bw.open_batch()
        rec = Recorder(*IDENTITY, bw.count[b:b + 1], bw.mean[b], bw.m2[b], np.zeros(1), trace, 10 ** 9, k, False)
        record_welford(np.array([v]), rec, k)
        bw.recorded += 1
    return bw


def naive_of(x):
    """Negative control: one-pass sums, ``var = (sum x^2 - n mean^2) / (n - 1)``."""
    n = len(x)
    s, s2 = 0.0, 0.0
    for v in x:
        s += v
        s2 += v * v
    return s / n, (s2 - s * s / n) / (n - 1)


@pytest.mark.parametrize("seed", [0, 1])
def test_numba_welford_recorder_matches_numpy_where_naive_sums_do_not(seed):
    """record_welford on random data with a large mean: mean and variance to ~1e-12, as numpy's."""
    x = np.random.default_rng(seed).normal(size=3000) + 1e6
    bw = welford_of(x, max_batches=2)  # 3000 values in one or two batches: Chan merges at most once
    n, mean, m2 = merge_many(*bw.used())
    assert n == 3000
    assert abs(mean[0] - x.mean()) <= 1e-12 * abs(x.mean())
    assert abs(m2[0] / (n - 1) / x.var(ddof=1) - 1) < 1e-9
    naive_mean, naive_var = naive_of(x)
    assert abs(naive_var / x.var(ddof=1) - 1) > 1e-4, "the negative control should have lost the variance"


def test_numba_recorder_writes_the_thinned_trace_rows():
    x = np.arange(12.0)
    bw = BatchWelford(1, 4)
    trace = np.full((4, 1), np.nan)
    for k, v in enumerate(x):
        b, _ = bw.open_batch()
        record_welford(np.array([v]), Recorder(*IDENTITY, bw.count[b:b + 1], bw.mean[b], bw.m2[b], np.zeros(1),
                                               trace, 3, k, False), k)
        bw.recorded += 1
    np.testing.assert_array_equal(trace[:, 0], [2.0, 5.0, 8.0, 11.0])  # recorded sweeps 3r + 2


def summary(bw, sl=slice(None)):
    count, mean, m2 = bw.used()
    return merge_many(count[sl], mean[sl], m2[sl])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_classic_and_split_rhat_from_welford_match_arviz(seed):
    rng = np.random.default_rng(seed)
    draws = 256  # a power of two: the batch halves are exactly the half-chains
    x = rng.normal(size=(4, draws)) + rng.normal(scale=0.3, size=(4, 1))
    bws = [welford_of(chain) for chain in x]
    whole = [summary(bw) for bw in bws]
    halves = []
    for bw in bws:
        B = bw.n_batches
        halves += [summary(bw, slice(0, B // 2)), summary(bw, slice(B // 2, B))]
    np.testing.assert_allclose(split_rhat(whole), az.rhat(x, method="identity"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(split_rhat(halves), az.rhat(x, method="split"), rtol=0, atol=1e-12)


def test_welford_batches_match_numpy():
    x = np.random.default_rng(3).normal(size=1000) * 3 + 7
    bw = welford_of(x, max_batches=16)
    n, mean, m2 = summary(bw)
    assert n == 1000 and 8 <= bw.n_batches <= 16
    np.testing.assert_allclose(mean, x.mean(), rtol=1e-13)
    np.testing.assert_allclose(m2 / (n - 1), x.var(ddof=1), rtol=1e-12)


def ar1(phi, n, chains, seed):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(chains, n))
    x = np.zeros((chains, n))
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


@pytest.mark.parametrize("phi", [0.5, 0.9])
@pytest.mark.parametrize("seed", [4, 5])
def test_integrated_time_of_ar1_within_its_error(phi, seed):
    x = ar1(phi, 20000, 4, seed)
    exact = (1 + phi) / (1 - phi)
    r = integrated_time(x)
    # Sokal: var(tau)/tau^2 ~ 2 (2M + 1) / N for window M and N draws in all.
    sigma = exact * np.sqrt(2 * (2 * r.window + 1) / x.size)
    assert r.status == "ok" and abs(r.tau - exact) < 4 * sigma + 0.05 * exact


def test_too_short_chain_gives_no_number():
    r = integrated_time(ar1(0.99, 500, 2, 6))
    assert r.status == "too short" and np.isnan(r.tau)


def test_rank_diagnostics_flag_a_chain_stuck_elsewhere():
    x = np.random.default_rng(7).normal(size=(4, 400, 2))
    x[0, :, 1] += 3.0  # negative control: one chain in another place
    d = rank_diagnostics(x)
    assert d["rhat"][0] < 1.01 and d["rhat"][1] > 1.1
    assert d["ess_bulk"][0] > 800


def _arviz_rank_diagnostics(x):
    """The same four diagnostics from arviz itself, over a (chain, draw, n_obs) array."""
    ds = az.convert_to_dataset({"W": x})
    return {"rhat": az.rhat(ds)["W"].values, "rhat_tail": az.rhat(ds, method="folded")["W"].values,
            "ess_bulk": az.ess(ds, method="bulk")["W"].values, "ess_tail": az.ess(ds, method="tail")["W"].values}


def _test_arrays():
    rng = np.random.default_rng(21)
    yield "normal", rng.normal(size=(4, 64, 3))
    yield "ar1, stuck chain", np.dstack([ar1(0.9, 200, 3, 22), ar1(0.5, 200, 3, 23) + np.array([[0.0], [0.0], [2.0]])])
    ties = rng.integers(0, 4, size=(2, 33, 2)).astype(float)  # many ties; an odd number of draws
    yield "ties, odd draws", ties
    wide = rng.normal(size=(8, 512, 2)) * np.array([1, 1, 1, 1, 1, 1, 1, 3.0])[:, None, None]
    yield "one wide chain", wide + 1e6  # a large offset: the variance's sums lose digits alike
    yield "one chain", rng.normal(size=(1, 40, 2))


@pytest.mark.parametrize("name, x", list(_test_arrays()), ids=[n for n, _ in _test_arrays()])
def test_numpy_rank_diagnostics_equal_arviz_bit_for_bit(name, x):
    """rank_diagnostics (numpy, no arviz import) gives arviz's R-hats and ESS exactly, ties and odd lengths included."""
    ours, theirs = rank_diagnostics(x), _arviz_rank_diagnostics(x)
    for key in theirs:
        np.testing.assert_array_equal(ours[key], theirs[key], err_msg=f"{name}: {key}")


def test_the_bit_for_bit_check_can_fail():
    """Negative control: np.var in place of arviz's summed-squares variance changes the last bits."""
    from mpiforce.analysis import rankstats
    x = np.random.default_rng(24).normal(size=(4, 100)) + 1e6
    split = rankstats._split(x)
    ours = rankstats._rhat(split)
    n = split.shape[1]
    numpy_var = np.sqrt((n * np.var(split.mean(1), ddof=1) / np.mean(np.var(split, axis=1, ddof=1)) + n - 1) / n)
    assert ours == az.rhat(x, method="split") and numpy_var != ours


@pytest.mark.e2e
def test_a_run_does_not_import_arviz(tmp_path):
    """The end-of-run diagnostics need no arviz: a whole run leaves it unimported (its import took seconds)."""
    import subprocess
    import sys
    from conftest import scene_text
    scene = tmp_path / "s.toml"
    scene.write_text(scene_text("s", packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0},
                                sampler=dict(chains=2, sweeps=40, burn_in=10, trace_draws=8)))
    code = ("import sys; from mpi4py import MPI; from mpiforce import load_scene, run_scene; "
            f"run_scene(load_scene({str(scene)!r}), MPI.COMM_SELF, out_path={str(tmp_path / 'o.h5')!r}); "
            "print('arviz' in sys.modules, 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_tail_rhat_flags_chains_that_differ_in_spread_only():
    """Same centre, one chain three times wider: the tail R-hat sees it, the bulk (location) R-hat does not."""
    import arviz as az
    x = np.random.default_rng(8).normal(size=(4, 400, 2))
    x[0, :, 1] *= 3.0  # negative control: one chain with another spread
    d = rank_diagnostics(x)
    bulk = az.rhat(az.convert_to_dataset({"W": x}), method="split")["W"].values
    assert d["rhat_tail"][0] < 1.01 and d["rhat_tail"][1] > 1.1
    assert bulk[1] < 1.01  # the location diagnostic alone would pass it


def test_warnings_name_a_low_bulk_ess_and_a_large_tail_rhat():
    from mpiforce.analysis.criteria import WARN_MIN_ESS, ensemble_warnings, ess_too_small
    fine = ensemble_warnings("loaded", dict(rhat=np.array([1.001]), ess=np.array([500.0]), ess_bulk=np.array([500.0]),
                                            rhat_tail=np.array([1.002])), trace_draws=2048)
    assert fine == []
    bad = ensemble_warnings("loaded", dict(rhat=np.array([1.001]), ess=np.array([500.0]),
                                           ess_bulk=np.array([43.0, np.nan]), rhat_tail=np.array([1.2, np.nan])),
                            trace_draws=2048)
    assert len(bad) == 2
    assert "tail R-hat 1.200" in bad[0] and "bulk ESS 43 < 100" in bad[1] and "2048 trace draws" in bad[1]
    assert ess_too_small(WARN_MIN_ESS - 1) and not ess_too_small(WARN_MIN_ESS) and not ess_too_small(np.nan)


@pytest.fixture
def target_scene(write_scene):
    def make(target, cap):
        path = write_scene("t.toml", packing={"layers": 3},
                           sampler=dict(chains=4, sweeps=500, burn_in=100, seed=3, target_G_err=target,
                                        max_sweeps=cap, trace_draws=256))
        return load_scene(path)
    return make


def test_target_run_stops_when_reached(tmp_path, comm, target_scene):
    out = tmp_path / "t.h5"
    res = run_scene(target_scene(0.01, 50000), comm, out_path=out)
    r = read_result(out)
    assert r.stop_reason == "target"
    assert np.nanmax(r.G_err[1:]) <= 0.01
    assert np.nanmax(r.loaded.rhat_rank_W) <= 1.01
    assert np.nanmin(r.loaded.ess_bulk_W) >= 400
    done = r.loaded.chains.sweeps_done
    assert np.all(done < 100 + 50000) and np.all(done % 500 == 100)
    assert res.status == "complete"


def test_target_run_hits_the_cap_and_says_so(tmp_path, comm, target_scene):
    out = tmp_path / "t.h5"
    run_scene(target_scene(1e-6, 1000), comm, out_path=out)
    r = read_result(out)
    assert r.stop_reason == "max_sweeps"
    assert any("not reached" in w for w in r.warnings)
    assert np.all(r.loaded.chains.sweeps_done == 1100)


def test_the_one_verdict_reads_the_limits_and_the_warnings():
    """converged only within every limit and without warnings (notes aside); the worst offender first."""
    from mpiforce.analysis.criteria import SINGLE_POINT_NOTE, target_verdict, verdict
    from mpiforce.analysis.verdict import sweeps_needed
    assert verdict(1.005, 800.0).converged
    assert verdict(None, None, warnings=[f"{SINGLE_POINT_NOTE}; computed exactly"]).converged  # a note
    v = verdict(1.05, 120.0, 0.02, 0.01, warnings=["loaded: worst R-hat 1.050 > 1.01: not converged"])
    assert not v.converged and v.offender.startswith("worst R-hat 1.0500") and v.others == 2
    assert verdict(1.005, 300.0).offender == "smallest bulk ESS 300 < 400"  # 400 for every run, not only targets
    assert verdict(1.005, 800.0, 0.02, 0.01).offender == "worst G_err 0.02 > target 0.01"
    assert verdict(1.005, 800.0, float("nan"), 0.01).offender.startswith("worst G_err nan")
    # A condition another part of the code warns about (a constraint violation, say) flows into the verdict.
    w = verdict(1.005, 800.0, warnings=["loaded: a point outside the polytope by 1e-3"])
    assert not w.converged and w.offender == "loaded: a point outside the polytope by 1e-3"
    # The stopping rule applies the same limits.
    assert target_verdict(0.005, 0.01, [np.array([1.005])], [np.array([800.0])])[0]
    assert not target_verdict(0.005, 0.01, [np.array([1.005])], [np.array([300.0])])[0]
    # The estimate of the sweeps still needed: G_err ~ 1/sqrt(sweeps), ESS ~ sweeps.
    assert sweeps_needed(1000, worst_err=0.02, target=0.01) == 4000
    assert sweeps_needed(1000, min_bulk_ess=100.0) == 4000
    assert sweeps_needed(1000, worst_rhat=1.005, min_bulk_ess=800.0) is None


def test_a_w_that_does_not_vary_is_exact_though_rounding_leaves_coefficients(tmp_path, comm, write_scene):
    """At a contact angle of 40 degrees the second layer's W is fixed, but its row of C holds coefficients of
    1.1e-16 (rounding). It must be reported as a constant (exact mean, no R-hat), not by an R-hat of its
    rounding noise, which a target run can never bring to 1.01."""
    from mpiforce.analysis.diagnostics import CONSTANT_COEFFICIENT, varies

    plan = load_scene(write_scene(packing={"kind": "rectangular", "layers": 4, "mu": 0.5, "angle": 40.0},
                                  load={"overload": 3.0},
                                  sampler={"chains": 4, "sweeps": 2000, "burn_in": 200, "seed": 5}))
    P = plan.polytope()
    M = P.width
    second = np.arange(M, 2 * M)
    residue = abs(P.C.tocsr()[second]).max(axis=1).todense()
    assert np.all((residue > 0) & (residue < 1e3 * np.finfo(float).eps))  # the model's rounding is there
    assert not varies(P, second).any() and varies(P, np.arange(2 * M, 3 * M)).all()
    naive = np.asarray(abs(P.C.tocsr()[second]).sum(axis=1)).ravel() > 0  # the old test: any coefficient
    assert naive.all()  # negative control: it calls them varying
    assert CONSTANT_COEFFICIENT < 1e-6  # far below any real coefficient (the smallest here: 1.3)
    run_scene(plan, comm, out_path=tmp_path / "o.h5")
    r = read_result(tmp_path / "o.h5")
    assert np.all(np.isnan(r.loaded.rhat_W[1])) and np.all(np.isnan(r.loaded.rhat_rank_W[1]))
    assert np.all(r.G_err[1] == 0) and np.all(r.loaded.mean_W[1] == P.w0[second])
    assert np.all(np.isfinite(r.loaded.rhat_W[2])) and np.all(r.G_err[2] > 0)
