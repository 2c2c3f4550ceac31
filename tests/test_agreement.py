"""mpiforce.agreement, in this process: errors agreed on as one collective error, a failure agreed on, messages.

The same functions under mpirun are exercised by test_mpi_inprocess (run by
test_e2e on two ranks) and by the stop and full-disk tests of test_e2e.
"""

import pytest

from mpiforce.agreement import Mailbox, first_failure, max_over_ranks, on_every_rank, on_root
from mpiforce.errors import SceneError
from mpiforce.store import OutputFileError


@pytest.mark.parametrize("agree", [on_root, on_every_rank])
@pytest.mark.parametrize("comm", ["none", "self"])
def test_a_user_error_is_raised_as_one_collective_error_of_its_class(agree, comm):
    from mpi4py import MPI
    comm = None if comm == "none" else MPI.COMM_SELF
    assert agree(comm, lambda: 7) == 7

    def refuse():
        raise OutputFileError("out.h5: no room")
    with pytest.raises(OutputFileError, match="out.h5: no room") as caught:
        agree(comm, refuse, catch=OutputFileError)
    assert caught.value.collective
    with pytest.raises(SceneError) as caught:
        agree(comm, refuse)
    assert caught.value.collective and type(caught.value) is SceneError


def test_a_bug_is_not_agreed_on():
    """Negative control: only the errors a user can cause are turned into collective ones."""
    def bug():
        raise ZeroDivisionError
    with pytest.raises(ZeroDivisionError):
        on_every_rank(None, bug)


def test_first_failure_and_maxima_alone(comm):
    assert first_failure(comm, None, 1.0) is None
    assert first_failure(comm, "disk full", 1.0) == "disk full"
    assert first_failure(None, "disk full", 1.0) == "disk full"
    assert max_over_ranks(comm, 3) == 3 and max_over_ranks(None, 3) == 3


def test_a_mailbox_delivers_in_order_without_blocking_the_sender(comm):
    box = Mailbox(comm.Dup(), tag=5)
    assert box.take() == []
    for n in range(3):
        box.post({"n": n}, dest=0)
    got = []
    while len(got) < 3:
        got += box.take()
    assert got == [(0, {"n": 0}), (0, {"n": 1}), (0, {"n": 2})]
    box.post("last", dest=0)
    assert box.wait_one() == (0, "last")
    box.settle()
    box.comm.Free()
