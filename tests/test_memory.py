"""Memory is checked before anything is built: the estimate, its parts, and the scenes that would not fit."""

import subprocess
import sys

import numpy as np
import pytest

from mpiforce import HexagonalPacking, RectangularPacking, SceneError, load_scene
from mpiforce.cli import main
from mpiforce.run import check_memory

pytestmark = pytest.mark.memory

@pytest.mark.parametrize("cls", [HexagonalPacking, RectangularPacking])
def test_size_estimate_matches_the_built_polytope(cls):
    """Dimensions exact; nonzeros of A at or above the truth, within 1.3x; of C and D, bounds."""
    for L, M in [(3, 7), (5, 11), (8, 17), (12, 9), (6, 41), (16, 33)]:
        packing = cls(L, M)
        size = packing.size()
        P = packing.polytope(__import__("mpiforce").Load(overload=3.0))
        assert (size.dim, size.n_constraints, size.n_grains, size.n_forces) == (P.dim, P.n_constraints,
                                                                                 P.C.shape[0], P.D.shape[0])
        assert P.A.nnz <= size.nnz_A <= 1.3 * P.A.nnz, (L, M, size.nnz_A, P.A.nnz)
        assert P.C.nnz <= size.nnz_C and P.D.nnz <= size.nnz_D, (L, M)


@pytest.mark.parametrize("boundary", [dict(lateral_sum="global"), dict(sides="walls"), dict(floor="flat"),
                                      dict(floor="flat", lateral_sum="global"), dict(floor="flat", sides="walls")])
def test_size_of_the_other_boundaries_matches_the_built_polytope(boundary):
    """Global lateral sum, walls, flat floor: dimensions and counts exact; nonzeros of A, C, D bounds."""
    for L, M in [(1, 5), (2, 5), (3, 7), (4, 9), (5, 11), (7, 5), (8, 17), (9, 7), (10, 21)]:
        if L == 1 and boundary.get("floor") == "flat":
            continue  # one layer on a flat floor has no free force (refused)
        packing = HexagonalPacking(L, M, lateral=2.0 if L == 1 else 1.0, **boundary)
        size = packing.size()
        P = packing.polytope(__import__("mpiforce").Load(overload=0.5))
        assert (size.dim, size.n_constraints, size.n_grains, size.n_forces) == (P.dim, P.n_constraints,
                                                                                 P.C.shape[0], P.D.shape[0]), (L, M)
        assert P.A.nnz <= size.nnz_A and P.C.nnz <= size.nnz_C and P.D.nnz <= size.nnz_D, (L, M)


HUGE = {  # scenes that pass the schema and the physics, then would exhaust the memory of any machine here
    "batches": {"sampler": {"batches": 1000000001}},
    "trace_draws": {"sampler": {"trace_draws": 1000000000000}},
    "chains": {"sampler": {"chains": 100000000}},
    "width": {"packing": {"width": 100001}},  # the largest width the schema accepts
    "layers": {"packing": {"layers": 2000}},
}


@pytest.mark.parametrize("case", sorted(HUGE))
def test_scenes_that_would_exhaust_memory_are_refused_before_anything_is_built(tmp_path, comm, capsys,
                                                                               write_scene, case):
    p = write_scene(**{"packing": {"layers": 6}, **{k: ({"layers": 6} | v if k == "packing" else v)
                                                    for k, v in HUGE[case].items()}})
    out = tmp_path / "o.h5"
    assert main(["run", str(p), "-o", str(out)], comm=comm) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "would need about" in err[0] and "GB is available (MemAvailable)" in err[0], err
    assert "traces" in err[0] and "model" in err[0]
    # Nothing was locked, built or checkpointed: no leftover blocks a later fresh run.
    assert not out.exists() and not (tmp_path / "o.h5.ckpt").exists() and not (tmp_path / "o.h5.lock").exists()


def test_the_check_compares_the_estimate_with_what_is_available(write_scene, comm):
    plan = load_scene(write_scene())
    need = plan.memory_need(1).total
    check_memory(plan, comm, available=need)
    with pytest.raises(SceneError, match="would need about"):  # negative control
        check_memory(plan, comm, available=need - 1)
    check_memory(plan, comm)  # this small scene fits this machine


@pytest.mark.e2e
def test_estimate_bounds_the_peak_memory_of_a_trace_heavy_run(tmp_path, write_scene):
    """The traces' part, measured: a run's peak RSS is under the estimate, and the estimate under 3x of it."""
    p = write_scene(packing={"kind": "rectangular", "layers": 10},
                    sampler={"chains": 4, "sweeps": 100, "burn_in": 5, "trace_draws": 16384})
    plan = load_scene(p)
    need = plan.memory_need(1)
    assert need.traces > need.model - 250 * 2 ** 20  # the traces dominate what the scene adds
    # VmHWM is this process image's own peak (ru_maxrss would count the forking parent's pages too).
    code = ("import sys; from mpiforce.cli import main; status = main(sys.argv[1:]); "
            "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')][0]); sys.exit(status)")
    proc = subprocess.run([sys.executable, "-c", code, "run", str(p), "-o", str(tmp_path / "o.h5")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    peak = int(proc.stdout.split()[-1]) * 1024
    print(f"peak RSS {peak / 2 ** 20:.0f} MB, estimate {need.describe()}")
    assert peak <= need.total <= 3 * peak, (peak / 2 ** 20, need.describe())
    assert np.isfinite(need.total)
