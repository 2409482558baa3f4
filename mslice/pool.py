"""Independent work on several processes, with the same results whatever their number."""

from __future__ import annotations

import contextlib
import functools
import itertools
import multiprocessing
import os
import signal
import warnings
from multiprocessing.connection import Connection, wait
from typing import Callable, Iterator, Sequence, TypeVar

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


def _worker_signals() -> None:
    """Workers leave SIGINT and SIGTERM to the parent, which stops them all itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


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
                        process.join()
                        self.done[j] = _Failed(RuntimeError("a worker process ended without a result (exit status "
                                                            f"{process.exitcode})"))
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
    """Forking without Python 3.12's warning at a fork while native threads (BLAS's) run: the workers only compute,
    and numpy's BLAS re-initialises after a fork."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*use of fork\\(\\) may lead to deadlocks",
                                category=DeprecationWarning)
        yield


class _Failed:
    """What a worker's work raised, handed back as its result (so that the pool is not torn down at once)."""

    def __init__(self, error: Exception):
        self.error = error


def _call(key: int, item):
    try:
        return _HANDED[key](item)
    except Exception as exc:
        return _Failed(exc)


