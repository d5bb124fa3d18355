"""Where batches of independent trials run: local processes or a Dask cluster.

An executor maps a picklable function over a list of argument tuples and
yields ``(position, result)`` as results arrive. The caller (one process: the
recorder stays single-writer) delivers the results; workers only compute and
return samples. Leaving the iteration early — Ctrl-C, a fault, ``close()`` —
cancels the work that has not finished.

* ``local``: :class:`concurrent.futures.ProcessPoolExecutor` with ``workers``
  processes (no pool at all for one worker: runs in the calling process).
* ``dask``: a ``dask.distributed`` cluster, the scheduler at
  ``DASK_SCHEDULER_ADDRESS`` (or ``address=``) when set, otherwise a
  ``LocalCluster`` of ``workers`` single-threaded worker processes started for
  the run and closed after it.

:func:`resolve_kind` picks ``dask`` when no kind is given and
``DASK_SCHEDULER_ADDRESS`` is set, ``local`` otherwise.

Local worker processes — the pool's and a ``LocalCluster``'s — end with the
process that started them, also when it is killed with SIGKILL
(:func:`benchctl.backends.lifeline.exit_with_parent`).
"""

from __future__ import annotations

import logging
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterator, Sequence

from benchctl.backends.lifeline import exit_with_parent

_log = logging.getLogger(__name__)

KINDS = ("local", "dask")
ENV_ADDRESS = "DASK_SCHEDULER_ADDRESS"


def resolve_kind(kind: str | None) -> str:
    """``kind`` if given; else ``dask`` when ``DASK_SCHEDULER_ADDRESS`` is set; else ``local``.

    Parameters
    ----------
    kind : str or None
        ``"local"``, ``"dask"``, or None / ``""`` to choose from the environment.

    Returns
    -------
    str
        ``"local"`` or ``"dask"``.

    Raises
    ------
    ValueError
        If ``kind`` is another string.
    """
    if kind is None or kind == "":
        return "dask" if os.environ.get(ENV_ADDRESS) else "local"
    if kind not in KINDS:
        raise ValueError(f"unknown executor {kind!r} (choose {' or '.join(KINDS)})")
    return kind


class LocalExecutor:
    """Local worker processes (or the calling process for ``workers == 1``)."""

    kind = "local"

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))

    def map(
        self, fn: Callable, args: Sequence[tuple], started: Callable[[], None] | None = None
    ) -> Iterator[tuple[int, Any]]:
        """``(position, fn(*a))`` as results arrive; ``started()`` is called once every task is
        submitted (the worker processes exist: the caller may start threads without a fork after them).

        With one worker or at most one task the tasks run in the calling process, one after another, in
        order, and ``started`` is not called. Leaving the iteration early cancels the tasks not yet done.

        Parameters
        ----------
        fn : callable
            The task function; picklable (a module-level function) for the process pool.
        args : sequence of tuple
            The positional arguments of each task (picklable).
        started : callable, optional
            Called without arguments once every task is submitted to the pool; default None.

        Yields
        ------
        position : int
            Index of the task in ``args``.
        result : object
            ``fn(*args[position])``; a task's exception is raised here.
        """
        if self.workers == 1 or len(args) <= 1:
            for i, a in enumerate(args):
                yield i, fn(*a)
            return
        ex = ProcessPoolExecutor(
            max_workers=min(self.workers, len(args)),
            initializer=exit_with_parent,
            initargs=(os.getpid(), signal.SIGKILL),
        )
        futs = {ex.submit(fn, *a): i for i, a in enumerate(args)}
        if started is not None:
            started()
        ok = False
        try:
            pending = set(futs)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=lambda f: futs[f]):
                    yield futs[f], f.result()
            ok = True
        finally:
            if not ok:
                for f in futs:
                    f.cancel()
            ex.shutdown(wait=ok, cancel_futures=not ok)

    def close(self) -> None:
        pass


class DaskExecutor:
    """A ``dask.distributed`` cluster: the scheduler at ``address``, or a fresh ``LocalCluster``."""

    kind = "dask"

    def __init__(self, workers: int = 1, address: str | None = None):
        self.workers = max(1, int(workers))
        self.address = address or os.environ.get(ENV_ADDRESS) or None
        self._client = None
        self._cluster = None

    def _connect(self):
        if self._client is None:
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError as e:  # pragma: no cover - optional dependency
                raise RuntimeError("--executor dask needs dask[distributed] (pip install 'dask[distributed]')") from e
            if self.address:
                self._client = Client(self.address)
            else:
                self._cluster = LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None
                )
                self._client = Client(self._cluster)
                self._client.wait_for_workers(self.workers)
                self._client.run(exit_with_parent, os.getpid(), int(signal.SIGKILL))
        return self._client

    def map(
        self, fn: Callable, args: Sequence[tuple], started: Callable[[], None] | None = None
    ) -> Iterator[tuple[int, Any]]:
        """``(position, fn(*a))`` as results arrive from the cluster, which is connected (or started) on
        first use. Leaving the iteration early cancels the tasks not yet done.

        Parameters
        ----------
        fn : callable
            The task function (picklable, sent to the workers).
        args : sequence of tuple
            The positional arguments of each task.
        started : callable, optional
            Called without arguments once every task is submitted; default None.

        Yields
        ------
        position : int
            Index of the task in ``args``.
        result : object
            ``fn(*args[position])``; a task's exception is raised here.
        """
        client = self._connect()  # without dask[distributed]: the RuntimeError that says how to install it
        from dask.distributed import as_completed

        futs = [client.submit(fn, *a, pure=False) for a in args]
        if started is not None:
            started()
        pos = {f.key: i for i, f in enumerate(futs)}
        ok = False
        try:
            for f in as_completed(futs):
                yield pos[f.key], f.result()
            ok = True
        finally:
            if not ok:
                try:
                    client.cancel(futs)
                except Exception as e:  # noqa: BLE001 - must not mask the error that ended the work
                    _log.warning("cancelling the Dask tasks failed: %s: %s", type(e).__name__, e)

    def close(self) -> None:
        for obj in (self._client, self._cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception as e:  # noqa: BLE001 - a cluster that does not close cleanly is still done
                    _log.warning("closing %s failed: %s: %s", type(obj).__name__, type(e).__name__, e)
        self._client = self._cluster = None


def make_executor(kind: str | None = None, workers: int = 1, address: str | None = None):
    """An executor of the resolved ``kind`` (see :func:`resolve_kind`).

    Parameters
    ----------
    kind : str or None, optional
        ``"local"``, ``"dask"``, or None (default) to choose from the environment.
    workers : int, optional
        Local worker processes, or the size of a ``LocalCluster`` started for the run; default 1
        (values below 1 count as 1).
    address : str or None, optional
        Dask scheduler address; default None: ``DASK_SCHEDULER_ADDRESS``, else a ``LocalCluster``.
        Not used by the local executor.

    Returns
    -------
    LocalExecutor or DaskExecutor
        The executor; call its ``close()`` when done.

    Raises
    ------
    ValueError
        If ``kind`` is not a known executor.
    """
    k = resolve_kind(kind)
    if k == "dask":
        return DaskExecutor(workers, address)
    return LocalExecutor(workers)
