"""The null-space bases of a network (mpiforce.model.network_basis, docs/networks.md "Parametrisation").

Both bases parametrise the same polytope of forces: on small networks the exact centroid's forces agree to
1e-9 (a wrong network, external load 10% larger, as the negative control); the height-ordered basis is the
sparser on the example packings; a checkpoint of one basis is refused by the other.
"""

from pathlib import Path

import numpy as np
import pytest

from mpiforce.harness import exact_centroid
from mpiforce.harness.networks import pile_network, rectangular_network
from mpiforce.model import NetworkLoad, network_packing
from mpiforce.store import read_network_file

NETWORKS = Path(__file__).resolve().parents[1] / "scenes" / "networks"
CASES = {  # arrays, mu, overload, loaded grain; d <= 6
    "pile-3-2-1": (pile_network([1, 2, 3], gravity=0.3), 0.0, 2.0, 0),
    "pile-2-frictional": (pile_network([2], gravity=0.5, radii=[0.5, 0.3]), 0.4, 1.0, 0),
    "rect-L2-M3": (rectangular_network(2, 3), 0.5, 2.0, 1),
}


def _centroid_forces(arrays, mu, F, grain, basis):
    P = network_packing(arrays, mu=mu, basis=basis).polytope(NetworkLoad(F, grain))
    t, _ = exact_centroid(P.A.toarray(), P.b, P.t0)
    return P.dim, P.forces(t)


@pytest.mark.parametrize("name", sorted(CASES))
def test_both_bases_give_the_same_ensemble(name):
    arrays, mu, F, grain = CASES[name]
    d_h, f_h = _centroid_forces(arrays, mu, F, grain, "height")
    d_q, f_q = _centroid_forces(arrays, mu, F, grain, "qr")
    assert d_h == d_q <= 6
    np.testing.assert_allclose(f_h, f_q, atol=1e-9)
    wrong = {**arrays, "external": 1.1 * arrays["external"]}
    _, f_wrong = _centroid_forces(wrong, mu, F, grain, "qr")
    assert np.abs(f_h - f_wrong).max() > 1e-3


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_the_height_basis_is_sparser_on_the_example_packing(mu):
    arrays = read_network_file(NETWORKS / "bidisperse50.npz")
    Z = {basis: network_packing(arrays, mu=mu, basis=basis)._basis().Z for basis in ("height", "qr")}
    assert Z["height"].shape == Z["qr"].shape
    assert Z["height"].nnz < 0.6 * Z["qr"].nnz  # measured: 614 against 1308, 3161 against 12986


def test_an_unknown_basis_is_refused():
    from mpiforce import ParameterError
    with pytest.raises(ParameterError, match="basis"):
        network_packing(rectangular_network(2, 3), mu=0.5, basis="svd")


def test_a_checkpoint_of_the_other_basis_is_refused(tmp_path):
    from mpiforce.store import Checkpoint, CheckpointError
    arrays = rectangular_network(2, 3)
    identity = {"format": 1, "model_version": 1, "scene": {}}
    old = Checkpoint(tmp_path / "ckpt", {**identity, **network_packing(arrays, mu=0.5, basis="qr").identity()})
    old.create()
    new = Checkpoint(tmp_path / "ckpt", {**identity, **network_packing(arrays, mu=0.5).identity()})
    with pytest.raises(CheckpointError, match="network_basis 'qr', this is 'height'"):
        new.validate()
