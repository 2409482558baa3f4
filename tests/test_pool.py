"""Work on worker processes: the same results on any number, in order, failures passed on, unasked work ended."""

from __future__ import annotations

import errno
import io
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from mslice.errors import MsliceError
from mslice.pool import in_pieces, map_in_order, pieces, side_by_side, write_in_order


def test_pieces_cover_every_index_once_in_order():
    for count in (0, 1, 7, 100):
        for jobs in (1, 2, 3):
            cut = pieces(count, jobs)
            assert [k for piece in cut for k in piece] == list(range(count))
            assert len(cut) == (1 if jobs == 1 or count == 0 else min(count, 4 * jobs))


def test_a_closure_maps_the_same_on_one_worker_or_two():
    offset = 3
    assert map_in_order(lambda k: k * k + offset, list(range(20)), 2) == map_in_order(
        lambda k: k * k + offset, list(range(20)), 1) == [k * k + 3 for k in range(20)]


def refuse():
    raise MsliceError("robots 1 and 2 cannot be kept apart")


@pytest.mark.parametrize("jobs", [1, 2])
def test_side_by_side_results_come_in_order_with_failures_passed_on(jobs):
    with side_by_side([refuse, lambda: 42], jobs) as (first, second):
        with pytest.raises(MsliceError, match="cannot be kept apart"):
            first()
        assert second() == 42


def test_work_nobody_waits_for_is_ended_with_the_block(tmp_path):
    marker = tmp_path / "pid"

    def long_work():
        marker.write_text(str(os.getpid()))
        time.sleep(60)

    with side_by_side([lambda: 1, long_work], 2) as (quick, _):
        assert quick() == 1
        for _ in range(100):
            if marker.exists() and marker.read_text():
                break
            time.sleep(0.05)
    pid = int(marker.read_text())
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"worker {pid} still runs after the block")


STOPPED_AS_FORKED = """
import os, signal, sys, time
from mslice.pool import side_by_side
parent, ran = os.getpid(), sys.argv[1]

def unwind(signum, frame):
    if os.getpid() != parent:
        open(ran, "w").write(str(os.getpid()))
        os._exit(0)
    raise InterruptedError

signal.signal(signal.SIGTERM, unwind)
for _ in range(150):
    with side_by_side([lambda: time.sleep(30)] * 2, 2):
        pass
"""


def test_a_worker_stopped_as_it_is_forked_never_runs_the_commands_handler(tmp_path):
    # The CLI unwinds on SIGTERM. A worker ended by its block as it was being forked (`mslice view --check` ends
    # work nobody waits for) took the signal with the parent's handler: it unwound the parent's command and carried
    # on as a second copy of it (under pytest, a second test session), or hung the parent waiting for it.
    ran = tmp_path / "ran"
    try:
        done = subprocess.run([sys.executable, "-c", STOPPED_AS_FORKED, str(ran)], capture_output=True, text=True,
                              timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("150 blocks ending their workers as they start took over 120 s: a worker never ended")
    assert not ran.exists(), f"worker {ran.read_text()} ran the parent's SIGTERM handler"
    assert done.returncode == 0 and done.stderr == "", done.stderr[-2000:]


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_failure_is_raised_in_order_after_the_others_have_handed_theirs_over(tmp_path, jobs):
    """The first item in order that fails is the one raised, though a later one fails sooner; on workers, every
    item still running finishes and hands its (large) result over before the pool ends, so that no worker is
    stopped while it holds the results pipe (a pool torn down then never ends)."""

    def work(k: int):
        if k == 1:
            time.sleep(0.3)
            raise MsliceError("item 1")
        if k == 2:
            raise MsliceError("item 2")
        time.sleep(0.6)
        (tmp_path / f"done{k}").write_text("")
        return bytes(20_000_000)

    with pytest.raises(MsliceError, match="item 1"):
        map_in_order(work, list(range(5)), jobs)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["done0"] if jobs == 1 else ["done0", "done3", "done4"])


def test_side_by_side_work_whose_process_dies_is_an_error_not_a_wait_forever():
    """A worker process that ends without handing a result back (killed, say) is an error at its result; the
    works beside it still give theirs."""

    def dies():
        os._exit(3)

    with side_by_side([lambda: 7, dies, lambda: 8], 2) as results:
        assert results[0]() == 7
        with pytest.raises(RuntimeError, match="exit status 3"):
            results[1]()
        assert results[2]() == 8


def block(k: int) -> bytes:
    """A block of text whose length varies with k (so that every item's bytes are told apart from its neighbours')."""
    return b"".join(b"%d,%d\n" % (k, j) for j in range(1000 + 997 * (k % 5)))


@pytest.mark.parametrize("jobs", [1, 2, 3])
def test_written_in_order_the_same_file_into_a_file_or_a_buffer(tmp_path, jobs):
    expected = b"head\n" + b"".join(block(k) for k in range(11))
    path = tmp_path / "out.csv"
    with open(path, "wb") as out:
        out.write(b"head\n")
        write_in_order(block, list(range(11)), out, jobs)
    assert path.read_bytes() == expected
    buffer = io.BytesIO()
    buffer.write(b"head\n")
    write_in_order(block, list(range(11)), buffer, jobs)
    assert buffer.getvalue() == expected


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_failing_block_is_raised_in_order_with_the_blocks_before_it_written(tmp_path, jobs):
    def work(k: int) -> bytes:
        if k == 3:
            time.sleep(0.2)
            raise MsliceError("block 3")
        if k == 4:
            raise MsliceError("block 4")
        return block(k)

    path = tmp_path / "out.csv"
    with open(path, "wb") as out, pytest.raises(MsliceError, match="block 3"):
        write_in_order(work, list(range(8)), out, jobs)
    assert path.read_bytes() == b"".join(block(k) for k in range(3))


def test_a_writer_that_dies_is_an_error_not_a_wait_forever(tmp_path):
    def work(k: int) -> bytes:
        if k == 5:
            os._exit(4)
        return block(k)

    with open(tmp_path / "out.csv", "wb") as out, pytest.raises(RuntimeError, match="exit status 4"):
        write_in_order(work, list(range(9)), out, 2)


@pytest.mark.parametrize("jobs", [2, 3])
def test_arrays_made_in_pieces_are_those_made_whole(jobs):
    t = np.linspace(0.0, 50.0, 10_001)

    def rows(part: slice):
        return np.sin(t[part]) * 3.0, (t[part] * 7).astype(np.int8), np.column_stack([t[part], -t[part]])

    whole, made = rows(slice(0, len(t))), in_pieces(rows, len(t), jobs)
    assert [a.dtype for a in made] == [np.float64, np.int8, np.float64] and made[2].shape == (10_001, 2)
    for a, b in zip(whole, made):
        assert np.array_equal(a, b)


def test_a_file_that_takes_no_splice_is_written_the_same(tmp_path, monkeypatch):
    """Refused after part of a block was moved: the rest of it, and every block after it, read and written."""
    splice, calls = os.splice, []

    def refuse(source, target, count):
        calls.append(count)
        if len(calls) == 1:
            return splice(source, target, min(count, 1000))
        raise OSError(errno.EINVAL, "Invalid argument")

    monkeypatch.setattr(os, "splice", refuse)
    path = tmp_path / "out.csv"
    with open(path, "wb") as out:
        write_in_order(block, list(range(7)), out, 2)
    assert path.read_bytes() == b"".join(block(k) for k in range(7))
    assert len(calls) == 2
