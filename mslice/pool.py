"""Independent work on several processes, with the same results whatever their number."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import io
import itertools
import mmap
import multiprocessing
import os
import pickle
import signal
import warnings
from multiprocessing.connection import Connection, wait
from typing import BinaryIO, Callable, Iterator, Sequence, TypeVar

import numpy as np

T = TypeVar("T")
R = TypeVar("R")


def cores() -> int:
    """The cores this process may run on: the default number of workers."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:
        return max(os.cpu_count() or 1, 1)


def pieces(count: int, jobs: int, per_worker: int = 4) -> list[range]:
    """``range(count)`` cut into consecutive pieces, a few for each of ``jobs`` workers (so that one slow piece
    does not hold the others up, and progress moves on), or one piece for one worker."""
    parts = min(count, 1 if jobs <= 1 else jobs * per_worker) or 1
    bounds = [count * k // parts for k in range(parts + 1)]
    return [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


PR_SET_PDEATHSIG = 1
"""prctl(2) option (Linux): the signal a process gets when its parent dies."""


STOPPING = {signal.SIGINT, signal.SIGTERM}
"""The signals that stop a command (:mod:`mslice.cli` unwinds on them), held off while a worker is forked."""


def _worker_signals() -> None:
    """Workers leave SIGINT and SIGTERM to the parent, which stops them all itself, and die with it where it is
    killed outright (SIGKILL leaves it no time to): else they work on, then print a broken pipe's traceback.

    A worker is forked with those signals blocked (:func:`_forking`) and takes them only now, with its own
    handling: one arriving sooner would run the parent's handler, and a worker unwinding the parent's command
    would carry on as a second copy of it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPPING)
    parent = os.getppid()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:
        os._exit(1)


def map_in_order(work: Callable[[T], R], items: Sequence[T], jobs: int) -> list[R]:
    """``work`` applied to every item, results in the items' order, on up to ``jobs`` worker processes (1: in this
    one). Workers are forked with ``work`` in hand, so it may be any function (a closure too) and use whatever the
    caller set up before; only the items and results travel pickled. The first item in order that fails is
    raised once the others have finished; the parent being stopped ends every worker."""
    return list(stream_in_order(work, items, jobs))


def stream_in_order(work: Callable[[T], R], items: Sequence[T], jobs: int) -> Iterator[R]:
    """:func:`map_in_order`, each result handed on as soon as it and those before it are done (so that a
    consumer writing them out need not hold them all)."""
    if jobs <= 1 or len(items) <= 1:
        yield from (work(item) for item in items)
        return
    key, pool = _forked(work, min(jobs, len(items)))
    with pool:
        results = pool.imap(functools.partial(_call, key), items, chunksize=1)
        for result in results:
            if isinstance(result, _Failed):
                # Every other worker finishes and hands its result over before the pool is torn down: one stopped
                # while handing a result over would hold the results pipe's lock, and the pool would never end.
                for _ in results:
                    pass
                raise result.error
            yield result


def write_in_order(work: Callable[[T], bytes], items: Sequence[T], out: BinaryIO, jobs: int) -> None:
    """``out.write(work(item))`` for every item in order, the bytes made on up to ``jobs`` worker processes: the
    same file whatever their number. Worker k makes items k, k + jobs, ... and writes each to a pipe of its own;
    this process moves them into ``out`` in order with splice(2) where it can (the kernel copies them to the file,
    nothing passes through Python), so that writing hundreds of megabytes costs it little. A work that fails is
    raised here, in order; a worker that dies is an error; this process being stopped ends every worker."""
    workers = min(jobs, len(items))
    if workers <= 1:
        for item in items:
            out.write(work(item))
        return
    context = multiprocessing.get_context("fork")
    crew: list[tuple[multiprocessing.Process, int]] = []
    try:
        for k in range(workers):
            receive, send = os.pipe()
            _widen(receive)
            process = context.Process(target=_write_items, args=(work, items[k::workers], send), daemon=True)
            try:
                with _forking():
                    process.start()
            finally:
                os.close(send)
            crew.append((process, receive))
        target = _file_number(out)
        for k in range(len(items)):
            process, receive = crew[k % workers]
            length = int.from_bytes(_read_exactly(receive, HEADER, process), "little", signed=True)
            if length < 0:
                raise pickle.loads(_read_exactly(receive, -length, process))
            if target is not None:
                out.flush()
                moved = _splice(receive, target, length, process)
                if moved == length:
                    continue
                target, length = None, length - moved
            out.write(_read_exactly(receive, length, process))
    finally:
        for process, receive in crew:
            process.terminate()
        for process, receive in crew:
            process.join()
            os.close(receive)


HEADER = 8
"""Bytes of the length (signed, little-endian) that precedes each item's bytes in a writer's pipe; a negative one
is that of the pickled exception its work raised."""


def _write_items(work: Callable[[T], bytes], items: Sequence[T], send: int) -> None:
    """A writer's process: each item's bytes, or what its work raised, written to the pipe ``send``."""
    _worker_signals()
    for item in items:
        try:
            data = work(item)
        except Exception as exc:
            failure = pickle.dumps(exc)
            _write_all(send, (-len(failure)).to_bytes(HEADER, "little", signed=True) + failure)
            return
        _write_all(send, len(data).to_bytes(HEADER, "little", signed=True))
        _write_all(send, data)


def _write_all(send: int, data: bytes) -> None:
    """Every byte of ``data`` written to the pipe (a write may take only part of it)."""
    view = memoryview(data)
    while len(view):
        view = view[os.write(send, view):]


def _widen(pipe: int) -> None:
    """The pipe made as large as an unprivileged process may (fewer wake-ups per megabyte), where it can be."""
    try:
        import fcntl

        fcntl.fcntl(pipe, fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError):
        pass  # the default size: only more wake-ups


def _file_number(out: BinaryIO) -> int | None:
    """The descriptor splice(2) may write ``out`` through, or None (no splice here, or no descriptor)."""
    if not hasattr(os, "splice"):
        return None
    try:
        return out.fileno()
    except (AttributeError, io.UnsupportedOperation):
        return None


def _splice(receive: int, target: int, length: int, process: multiprocessing.Process) -> int:
    """Up to ``length`` bytes moved from the pipe to the file by the kernel: how many (fewer only where the file
    takes no splice; the caller copies the rest itself)."""
    moved = 0
    while moved < length:
        try:
            count = os.splice(receive, target, length - moved)
        except OSError as exc:
            if exc.errno in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
                return moved
            raise
        if count == 0:
            raise _death(process)
        moved += count
    return moved


def _read_exactly(receive: int, length: int, process: multiprocessing.Process) -> bytes:
    """The next ``length`` bytes of the pipe."""
    parts = []
    while length:
        part = os.read(receive, min(length, 1 << 20))
        if not part:
            raise _death(process)
        parts.append(part)
        length -= len(part)
    return b"".join(parts)


def _death(process: multiprocessing.Process) -> RuntimeError:
    """The error of a worker that ended without handing its result over."""
    process.join()
    return RuntimeError(f"a worker process ended without a result (exit status {process.exitcode})")


def in_pieces(work: Callable[[slice], Sequence[np.ndarray]], count: int, jobs: int) -> list[np.ndarray]:
    """The arrays of ``count`` rows that ``work(slice(0, count))`` makes, made in consecutive pieces of rows on up
    to ``jobs`` worker processes, each writing its piece into memory this process shares: no copy of millions of
    rows travels back. ``work`` makes each row from that row's inputs alone, so the arrays are the same whatever
    the number of workers. They stay in that shared memory: a worker forked later must not write into them (none
    does: workers compute and hand results back)."""
    if jobs <= 1 or count < 2:
        return list(work(slice(0, count)))
    first = work(slice(0, 1))
    out = [shared_zeros((count,) + a.shape[1:], a.dtype) for a in first]

    def piece(rows: range) -> None:
        for target, made in zip(out, work(slice(rows.start, rows.stop))):
            target[rows.start:rows.stop] = made

    map_in_order(piece, pieces(count, jobs), jobs)
    return out


def shared_zeros(shape: tuple[int, ...], dtype) -> np.ndarray:
    """An array of zeros in memory that processes forked from this one write into and this one sees."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    return np.frombuffer(mmap.mmap(-1, max(size, 1)), dtype=dtype, count=int(np.prod(shape))).reshape(shape)


@contextlib.contextmanager
def meanwhile(work: Callable[[], R], jobs: int) -> Iterator[Callable[[], R]]:
    """``work`` started on a worker process while the caller goes on; yields the function that waits for its
    result (with ``jobs`` 1, that function does the work itself). Leaving the block ends the worker."""
    with side_by_side([work], jobs) as (result,):
        yield result


@contextlib.contextmanager
def side_by_side(works: Sequence[Callable[[], R]], jobs: int) -> Iterator[list[Callable[[], R]]]:
    """Each of ``works`` started on up to ``jobs`` worker processes while the caller goes on; yields, for each,
    the function that waits for its result (with ``jobs`` 1, that function does the work itself, when called).
    Leaving the block ends the workers, and with them any work whose result nobody asked for."""
    if jobs <= 1:
        yield list(works)
        return
    crew = _Crew(works, min(jobs, len(works)))
    try:
        yield [functools.partial(crew.result, k) for k in range(len(works))]
    finally:
        crew.end()


class _Crew:
    """Works each on a forked process of its own, up to ``size`` at once, each handing its result back over a pipe
    of its own: a process ended while it sends (its work no longer wanted) holds nothing another one needs, as a
    pool's worker would hold the shared results pipe's lock."""

    def __init__(self, works: Sequence[Callable[[], R]], size: int):
        self.works, self.size, self.started = works, size, 0
        self.running: dict[int, tuple[multiprocessing.Process, Connection]] = {}
        self.done: dict[int, object] = {}
        self._start()

    def _start(self) -> None:
        context = multiprocessing.get_context("fork")
        while self.started < len(self.works) and len(self.running) < self.size:
            receive, send = context.Pipe(duplex=False)
            process = context.Process(target=_run, args=(self.works[self.started], send), daemon=True)
            with _forking():
                process.start()
            send.close()
            self.running[self.started] = process, receive
            self.started += 1

    def result(self, k: int):
        """Work ``k``'s result, or what it raised, raised here; waits for it, collecting others as they end."""
        while k not in self.done:
            ready = wait([receive for _, receive in self.running.values()])
            for j, (process, receive) in list(self.running.items()):
                if receive in ready:
                    try:
                        self.done[j] = receive.recv()
                    except EOFError:
                        self.done[j] = _Failed(_death(process))
                    receive.close()
                    process.join()
                    del self.running[j]
            self._start()
        result = self.done.pop(k)
        if isinstance(result, _Failed):
            raise result.error
        return result

    def end(self) -> None:
        """Every process still running ended."""
        for process, _ in self.running.values():
            process.terminate()
        for process, receive in self.running.values():
            process.join()
            receive.close()
        self.running.clear()


def _run(work: Callable[[], R], send: Connection) -> None:
    """A crew's process: the work, its result (or what it raised) sent back."""
    _worker_signals()
    try:
        result = work()
    except Exception as exc:
        result = _Failed(exc)
    send.send(result)
    send.close()


_HANDED: dict[int, Callable] = {}
"""The work of pools being forked, by key: each worker finds it in its copy of this process."""

_KEYS = itertools.count()


def _forked(work: Callable, workers: int):
    """A pool of forked workers that hold ``work`` under the returned key."""
    key = next(_KEYS)
    _HANDED[key] = work
    try:
        with _forking():
            return key, multiprocessing.get_context("fork").Pool(workers, initializer=_worker_signals)
    finally:
        del _HANDED[key]


@contextlib.contextmanager
def _forking() -> Iterator[None]:
    """Forking with SIGINT and SIGTERM blocked, so that a worker takes them only once it handles them its own way
    (:func:`_worker_signals`; this process takes one that came meanwhile as the block ends), and without Python
    3.12's warning at a fork while native threads (BLAS's) run: the workers only compute, and numpy's BLAS
    re-initialises after a fork."""
    held = signal.pthread_sigmask(signal.SIG_BLOCK, STOPPING)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*use of fork\\(\\) may lead to deadlocks",
                                    category=DeprecationWarning)
            yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


class _Failed:
    """What a worker's work raised, handed back as its result (so that the pool is not torn down at once)."""

    def __init__(self, error: Exception):
        self.error = error


def _call(key: int, item):
    try:
        return _HANDED[key](item)
    except Exception as exc:
        return _Failed(exc)


