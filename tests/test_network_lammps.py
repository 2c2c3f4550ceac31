"""A network read from a LAMMPS dump pair (mpiforce.store.lammps_dump, docs/networks.md "A LAMMPS dump").

The example dumps under scenes/networks/ (written by scripts/lammps_example.py: atoms out of id order, extra
columns, pairs within the cutoff that do not touch) must give the network of lammps_strip.npz exactly; each
malformed dump and each bad scene key is refused in one line.
"""

from pathlib import Path

import numpy as np
import pytest

from mpiforce import SceneError
from mpiforce.model import Network
from mpiforce.store import read_network_file

NETWORKS = Path(__file__).resolve().parents[1] / "scenes" / "networks"
GRAINS, PAIRS = NETWORKS / "lammps_strip.grains.dump", NETWORKS / "lammps_strip.pairs.dump"
KEYS = dict(contacts_file=str(PAIRS), floor_y=0.0, weight_per_area=0.1)


def test_the_dump_pair_is_the_network_written_as_npz():
    got = read_network_file(GRAINS, **KEYS)
    want = read_network_file(NETWORKS / "lammps_strip.npz")
    assert sorted(got) == sorted(want)
    for name in want:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    # the pairs dump lists the horizontal neighbours too (within the cutoff, not touching): 28 pairs, 16 contacts
    assert len(got["contacts"]) == 16 and Network.from_arrays(got).digest() == Network.from_arrays(want).digest()


def test_a_wrong_floor_or_weight_is_another_network():
    """Negative control: the comparison above can fail (floor under no grain; another weight)."""
    want = read_network_file(NETWORKS / "lammps_strip.npz")
    assert len(read_network_file(GRAINS, **{**KEYS, "floor_y": -0.01})["supports"]) == 0
    assert not np.array_equal(read_network_file(GRAINS, **{**KEYS, "weight_per_area": 0.2})["external"],
                              want["external"])


def test_the_scene_reads_the_dumps_beside_it():
    from mpiforce.run.plan import load_scene
    plan = load_scene(NETWORKS / "lammps_strip.toml")
    want = Network.from_arrays(read_network_file(NETWORKS / "lammps_strip.npz"))
    assert plan.packing.network.digest() == want.digest() and plan.packing.dim == 5
    assert plan.scene.values["packing.contacts_file"] == str(PAIRS)


def _edit(tmp_path, which, old, new, count=1):
    """Copies of the dump pair with ``old`` replaced by ``new`` in one of them; the keys that read them."""
    paths = {}
    for name, src in (("grains", GRAINS), ("pairs", PAIRS)):
        text = src.read_text()
        if name == which:
            assert old in text
            text = text.replace(old, new, count)
        paths[name] = tmp_path / f"strip.{name}.dump"
        paths[name].write_text(text)
    return paths["grains"], {**KEYS, "contacts_file": str(paths["pairs"])}


@pytest.mark.parametrize("which,old,new,match", [
    ("grains", "id type x y radius", "id type x y diameter", "no column 'radius'"),
    ("grains", "id type x y radius", "id type x z radius", "no column 'y'"),
    ("pairs", "index c_pairs[1] c_pairs[2]", "index c_pairs[1] c_dist", "no pair of atom-id columns"),
    ("pairs", "\n1 101 105\n", "\n1 101 999\n", "strip.pairs.dump:10: c_pairs[2] names atom 999, which"),
    ("pairs", "\n1 101 105\n", "\n1 101 101\n", "strip.pairs.dump:10: a pair of atom 101 with itself"),
    ("grains", "\n105 1 0.6 1.3 0.505\n", "\n105 1 nan 1.3 0.505\n", "strip.grains.dump:10: x = nan: every value"),
    ("grains", "\n105 1 0.6 1.3 0.505\n", "\n105 1 0.6 1.3 big\n", "strip.grains.dump:10: radius = 'big' is not"),
    ("grains", "\n105 1 0.6 1.3 0.505\n", "\n101 1 0.6 1.3 0.505\n", "atom id 101 is listed twice"),
    ("grains", "\n105 1 0.6 1.3 0.505\n", "\n105 1 0.6 1.3\n", "strip.grains.dump:10: 4 values for the 5 columns"),
    ("grains", "NUMBER OF ATOMS\n12", "NUMBER OF ATOMS\n13", "the ATOMS table ends after 12 of its 13 rows"),
    ("pairs", "250000", "250001", "timestep 250001, but"),
    ("grains", "ITEM: TIMESTEP", "TIMESTEP", "no 'ITEM: TIMESTEP' line"),
])
def test_a_malformed_dump_is_refused_in_one_line(tmp_path, which, old, new, match):
    grains, keys = _edit(tmp_path, which, old, new)
    with pytest.raises(SceneError) as exc:
        read_network_file(grains, **keys)
    assert match in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


@pytest.mark.parametrize("keys,match", [
    ({"floor_y": 0.0}, "needs packing.contacts_file"),
    ({"contacts_file": str(PAIRS)}, "give packing.floor_y"),
])
def test_a_dump_without_its_scene_keys_is_refused(keys, match):
    with pytest.raises(SceneError, match=match):
        read_network_file(GRAINS, **keys)


def test_the_dump_keys_are_refused_for_another_file():
    with pytest.raises(SceneError, match=r"packing.floor_y applies to a LAMMPS dump \(.dump, .lammpstrj\) only"):
        read_network_file(NETWORKS / "lammps_strip.npz", floor_y=0.0)


@pytest.mark.parametrize("override,match", [
    ("packing.weight_per_area=-1", "packing.weight_per_area must be a finite number >= 0, got -1.0"),
    ("packing.floor_y=nan", "packing.floor_y must be a finite number, got nan"),
    ("packing.floor_y='low'", "packing.floor_y must be int or float"),
])
def test_bad_dump_keys_are_refused_by_the_schema(override, match):
    from mpiforce.scene import read_scene
    with pytest.raises(SceneError, match=match):
        read_scene(NETWORKS / "lammps_strip.toml", [override])


def test_the_dump_keys_do_not_apply_to_a_lattice():
    from mpiforce.scene import validate
    with pytest.raises(SceneError, match="packing.floor_y does not apply to a hexagonal packing"):
        validate({"packing.kind": "hexagonal", "packing.layers": 3, "load.overload": 1.0, "packing.floor_y": 0.0})
