"""The Packing protocol (mpiforce/model/packing.py): every packing meets it, and its members mean what they say.

Each packing is checked on a small instance: its members' shapes against the polytope it builds (the rows of
``C`` and ``D``), its grid, its recorded and response rows.  The negative control is a packing that lacks a
member: the check must name it, and ``isinstance(..., Packing)`` must refuse it.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mpiforce.harness.networks import pile_network
from mpiforce.model import (PACKINGS, HexagonalPacking, Load, NetworkLoad, Packing, RectangularPacking,
                            horizontal_fluctuation, missing_members, network_packing)
from mpiforce.model.packing import protocol_members

EXAMPLES = {
    "hexagonal periodic": (HexagonalPacking(3), Load(2.0)),
    "hexagonal walls, flat floor": (HexagonalPacking(4, 7, lateral=1.5, sides="walls", floor="flat"), Load(1.0)),
    "rectangular": (RectangularPacking(3), Load(2.0)),
    "network": (network_packing(pile_network([3]), mu=0.3), NetworkLoad(1.0, 0)),
}


def test_every_registered_packing_is_an_example():
    assert {p.kind for p, _ in EXAMPLES.values()} == set(PACKINGS)


@pytest.mark.parametrize("kind", sorted(PACKINGS))
def test_every_packing_class_has_every_member(kind):
    assert missing_members(PACKINGS[kind]) == ()


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_members_agree_with_the_polytope(name):
    packing, load = EXAMPLES[name]
    assert isinstance(packing, Packing) and missing_members(packing) == ()
    assert isinstance(load, packing.load_class)
    P = packing.polytope(load)
    L, M = packing.layers, packing.width
    assert P.packing is packing and P.dim == packing.dim == packing.size().dim
    assert packing.grains().shape == packing.positions().shape == (L, M) and packing.grains().dtype == bool
    assert np.array_equal(np.isnan(packing.positions()), ~packing.grains())
    assert P.C.shape[0] >= L * M and packing.contacts().size == P.D.shape[0]
    assert np.array_equal(np.isfinite(P.d0), packing.contacts().ravel())  # the forces that exist, and only those
    assert packing.force_names and all(isinstance(q, str) for q in packing.force_names)
    rows = packing.recorded_rows(range(1, L + 1))
    assert rows.dtype.kind == "i" and 0 <= rows.min() and rows.max() < P.C.shape[0]
    assert np.all(np.isfinite(P.w0[rows]))  # a recorded row is a grain (or a force), never an empty slot
    deep = packing.response_rows(rows)
    assert deep.dtype == bool and deep.shape == rows.shape and deep.any()
    assert isinstance(packing.identity(), dict) and isinstance(packing.describe(), str)
    assert (packing.network is None) == (packing.kind != "network")
    assert packing.exact_baseline(load) is None or packing.exact_baseline(load).shape == (L, M)
    for answer in (packing.horizontal_fluctuation(P), packing.horizontal_forces(P)):
        if answer is not None:
            D, d0 = answer
            assert D.shape == (L * M, P.dim) and d0.shape == (L * M,)


@pytest.mark.parametrize("name", ["hexagonal periodic", "rectangular"])
def test_from_parameters_builds_the_packing_of_its_fields(name):
    packing, _ = EXAMPLES[name]
    values = {f.name: getattr(packing, f.name) for f in dataclasses.fields(packing)}
    assert type(packing).from_parameters(values, None) == packing


def test_the_network_is_built_from_its_file_by_the_reader_it_is_given():
    arrays = pile_network([3])
    read = []

    def reader(path):
        read.append(path)
        return arrays

    packing = PACKINGS["network"].from_parameters({"file": "pile.csv", "mu": 0.0}, reader)
    assert read == ["pile.csv"] and packing.width == len(arrays["position"]) and packing.identity()["network_sha256"]


def test_the_fluctuation_is_the_packings_own():
    """The model's function asks the packing: the rectangular one's ``Ta``, the hexagonal one's ``h`` difference."""
    P = RectangularPacking(3).polytope(Load(2.0))
    D, d0 = horizontal_fluctuation(P)
    t = P.t0 + 0.01
    assert np.allclose(D @ t + d0, P.forces(t)[..., 1].ravel())
    H = HexagonalPacking(3).polytope(Load(2.0))
    D, d0 = horizontal_fluctuation(H)
    h = H.forces(H.t0)[..., 0]
    assert np.allclose(D @ H.t0 + d0, (h - np.roll(h, 1, axis=1)).ravel())
    net = network_packing(pile_network([3]))
    assert horizontal_fluctuation(net.polytope(NetworkLoad(1.0))) is None


def test_negative_control_a_missing_member_is_named():
    class Bare:
        kind = "bare"
        layers, width = 1, 3

    assert "polytope" in missing_members(Bare) and "contacts" in missing_members(Bare)
    assert not isinstance(Bare(), Packing)
    partial = type("Partial", (), {n: None for n in protocol_members() if n != "recorded_rows"})
    assert missing_members(partial) == ("recorded_rows",)
    assert not isinstance(partial(), Packing)


STATIC = '''
from mpiforce.model import PACKINGS, HexagonalPacking, NetworkPacking, Packing, RectangularPacking


def takes(p: Packing) -> int:
    return p.layers


class NoRows(RectangularPacking):
    recorded_rows = None  # type: ignore[assignment]


takes(HexagonalPacking(3))
takes(RectangularPacking(3))
takes(NetworkPacking("f", 0.0))
takes(NoRows(3))  # negative control
'''


@pytest.mark.slow
def test_every_packing_meets_the_protocol_for_the_type_checker(tmp_path):
    """mypy accepts each packing where a Packing is asked for, and refuses one whose member is not a method."""
    import os
    import subprocess
    import sys
    pytest.importorskip("mypy")
    root = str(Path(__file__).parent.parent)
    (tmp_path / "check.py").write_text(STATIC)
    out = subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports", "--follow-imports=silent",
                          "--cache-dir", str(tmp_path / "cache"), "check.py"], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "MYPYPATH": root}, timeout=600)
    errors = [line for line in out.stdout.splitlines() if ": error:" in line]
    negative = STATIC.splitlines().index("takes(NoRows(3))  # negative control") + 1
    assert [int(e.split(":")[1]) for e in errors] == [negative], out.stdout
