"""Dispersed starts: each chain from its own point strictly inside, seeded, and R-hat that sees them.

The R-hat test has its negative control: chains far shorter than tau from
dispersed starts must be flagged (R-hat above the package's limit), chains of
hundreds of tau from the same starts must not be.
"""

import dataclasses

import numpy as np
import pytest

from mpiforce import hexagonal_packing, rectangular_packing
from mpiforce.analysis.convergence import trace_diagnostics
from mpiforce.analysis.criteria import RHAT_LIMIT
from mpiforce.chains import ChainRunner, ChainSettings, chain_seed, run_chains, start_point
from mpiforce.chains.starts import SHRINK


def polytopes():
    return {"rectangular": rectangular_packing(5, overload=3.0, mu=0.5),
            "hexagonal": hexagonal_packing(5, overload=4.0)}


def rows_of(P):
    rows = np.arange(P.width, P.layers * P.width)
    return rows[np.diff(P.C.indptr)[rows] > 0]


@pytest.mark.parametrize("kind", ["rectangular", "hexagonal"])
def test_dispersed_starts_are_inside_apart_and_seeded(kind):
    P = polytopes()[kind]
    starts = np.array([start_point(P, "dispersed", chain_seed(3, 0, c).spawn(1)[0]) for c in range(6)])
    slack0 = P.slack(P.t0)
    for t in starts:
        # Strictly inside, with at least (1 - SHRINK) of t0's smallest slack (up to the vertex's rounding).
        assert P.slack(t).min() >= (1 - SHRINK) * slack0.min() * (1 - 1e-6)
    # Apart: every pair of starts differs, and none is t0.
    gaps = np.linalg.norm(starts[:, None] - starts[None], axis=2)
    assert np.all(gaps[~np.eye(6, dtype=bool)] > 1e-3 * np.linalg.norm(starts[0] - P.t0))
    assert np.all(np.linalg.norm(starts - P.t0, axis=1) > 0)
    # Seeded: the same seed gives the same bits, another seed another point.
    again = start_point(P, "dispersed", chain_seed(3, 0, 2).spawn(1)[0])
    assert again.tobytes() == starts[2].tobytes()
    assert not np.array_equal(start_point(P, "dispersed", chain_seed(4, 0, 2).spawn(1)[0]), starts[2])
    assert np.array_equal(start_point(P, "interior", chain_seed(3, 0, 2).spawn(1)[0]), P.t0)


def test_a_chain_starts_at_its_point_whoever_creates_it():
    """The runner's chain c starts where start_point says, in any order of creation (rank invariance)."""
    P = polytopes()["rectangular"]
    settings = ChainSettings("coordinate-hit-and-run", 10, 0, 9)
    a = ChainRunner(P, settings, 1, rows_of(P))
    b = ChainRunner(P, settings, 1, rows_of(P))
    first = [a.new_chain(c).state.t for c in (0, 1, 2)]
    later = [b.new_chain(c).state.t for c in (2, 1, 0)][::-1]
    for x, y, c in zip(first, later, range(3), strict=False):
        assert x.tobytes() == y.tobytes()
        assert x.tobytes() == start_point(P, "dispersed", chain_seed(9, 1, c).spawn(1)[0]).tobytes()


def test_the_markov_stream_does_not_depend_on_the_start():
    """The start draws from its own stream: after the start, both chains draw the same numbers."""
    P = polytopes()["hexagonal"]
    runners = [ChainRunner(P, ChainSettings("coordinate-hit-and-run", 10, 0, 2, start=s), 0, rows_of(P))
               for s in ("dispersed", "interior")]
    chains = [r.new_chain(4) for r in runners]
    assert chains[0].state.rng.random() == chains[1].state.rng.random()


def max_rhat(P, sweeps, burn_in, start="dispersed"):
    rows = rows_of(P)
    settings = ChainSettings("coordinate-hit-and-run", sweeps, burn_in, 5, trace_draws=256, start=start)
    chains = run_chains(P, settings, range(4), 0, rows)
    return float(np.nanmax(trace_diagnostics(chains, len(rows)).rhat_rank))


def test_rhat_flags_chains_too_short_for_their_dispersed_starts():
    """Rectangular L = 5, F = 3, mu = 0.5, the default moves (with the wheels):
    4 chains of 20 sweeps without burn-in measured max R-hat 1.31, of 100 sweeps 1.05, of 20,000 sweeps after
    1,000: 1.009.  (Before the wheels 50 sweeps gave 1.8 and 20,000 1.007.)"""
    P = polytopes()["rectangular"]
    short = max_rhat(P, 20, 0)
    assert short > 1.1 > RHAT_LIMIT
    # Negative control: the same starts, chains of hundreds of tau, are not flagged.
    long = max_rhat(P, 20000, 1000)
    assert long < 1.02
    # Between the two, R-hat falls as the chains grow.
    assert short > max_rhat(P, 100, 0) > long


LIFTED = {"rectangular": lambda: rectangular_packing(5, overload=3.0, mu=0.5),
          "rectangular Ta, gravity": lambda: rectangular_packing(4, overload=1.0, mu=0.3, gravity=0.2,
                                                                free_variable="Ta"),
          "hexagonal": lambda: hexagonal_packing(5, overload=4.0),
          "hexagonal global sum, flat floor": lambda: hexagonal_packing(4, overload=0.5, lateral_sum="global",
                                                                        floor="flat")}


@pytest.mark.parametrize("kind", list(LIFTED))
def test_the_lifted_form_is_the_polytope(kind):
    """With the forces as variables (a few nonzeros a row), the balance rows hold at f = D t + d0 and the
    constraint rows equal A t + b, at any t; and they fix f: no other f balances."""
    P = LIFTED[kind]()
    lf = P.lifted
    rng = np.random.default_rng(1)
    for _ in range(3):
        t = rng.standard_normal(P.dim)
        z = np.concatenate([t, np.nan_to_num(P.D @ t + P.d0)])
        assert np.abs(lf.E @ z - lf.e).max() < 1e-12
        np.testing.assert_allclose(lf.S @ z + lf.s, P.slack(t), rtol=0, atol=1e-12)
        # Negative control: another f (one force moved) breaks a balance row.
        z[P.dim + 7] += 0.1
        assert np.abs(lf.E @ z - lf.e).max() > 0.05
    # As sparse as the layers: a bounded number of nonzeros a row, where A holds a cone.
    assert lf.E.nnz / lf.E.shape[0] < 12 and lf.S.nnz / lf.S.shape[0] <= 2


@pytest.mark.parametrize("kind", ["rectangular", "hexagonal"])
def test_the_vertex_from_the_lifted_form_is_the_vertex_in_t(kind):
    """The start solves its programme in the lifted form; the vertex is the one solved in t. A lifted form
    that does not match the polytope (here: another load's) is caught, and the programme solved in t."""
    from mpiforce.chains.starts import _vertex
    P = polytopes()[kind]
    g = np.random.default_rng(2).standard_normal(P.dim)
    in_t = _vertex(dataclasses.replace(P, lifted=None), g)
    assert np.abs(_vertex(P, g) - in_t).max() < 1e-8
    other = (rectangular_packing(5, overload=-0.9, mu=0.2) if kind == "rectangular"
             else hexagonal_packing(5, overload=-0.9)).lifted
    mismatched = dataclasses.replace(P, lifted=other)
    assert np.abs(_vertex(mismatched, g) - in_t).max() < 1e-8
