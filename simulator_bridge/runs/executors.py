"""Where the runs of a sweep execute: one small interface over three engines.

:func:`open_executor` gives a :class:`RunAll` for ``kind``:

* ``"local"``: the local process pool (:class:`concurrent.futures.ProcessPoolExecutor` with
  ``jobs`` workers; ``jobs = 1`` runs in this process, one task after the other);
* ``"dask"``: a Dask distributed cluster, the one at ``address`` (``tcp://HOST:PORT``, a running
  scheduler) or else a ``distributed.LocalCluster`` of ``jobs`` single-threaded worker processes
  on 127.0.0.1, started here and closed when the block ends (extra ``kuramoto-v2x[dask]``);
* ``"ray"``: Ray, the cluster at ``address`` or else a local one with ``jobs`` CPUs (extra
  ``kuramoto-v2x[ray]``).

Each engine is imported only when chosen. A :class:`RunAll` is called with a picklable function
and a list of argument tuples, submits every call as one task and yields ``(args, result)``
as each task finishes (in completion order; the caller orders the results). A task's exception
is raised where its result is taken. No engine sees the file system of the caller: arguments
and results travel by pickling, so a remote cluster needs no shared directory.

Dask's local workers are spawned processes: a script that opens a local ``dask`` executor at
import level needs the usual ``if __name__ == "__main__":`` guard (``kv2x`` has it).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Protocol

#: The executors ``kv2x sweep --executor`` accepts.
EXECUTORS = ("local", "dask", "ray")
#: Seconds to wait for a remote scheduler at ``address`` before giving up.
CONNECT_TIMEOUT_S = 20.0


class ExecutorError(Exception):
    """An executor that cannot start: a missing extra, a bad or unreachable address."""


class RunAll(Protocol):
    """Submit ``fn(*args)`` for every ``args`` of ``calls``; yield ``(args, result)`` as done."""

    def __call__(
        self, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[tuple[Any, ...], Any]]: ...


def _workers(jobs: int | None) -> int:
    return jobs or os.cpu_count() or 1


@contextmanager
def open_executor(
    kind: str, *, jobs: int | None = None, address: str | None = None
) -> Iterator[RunAll]:
    """The executor ``kind`` (one of :data:`EXECUTORS`) for the duration of the block.

    ``jobs`` [workers] sizes a pool or cluster started here (default: all cores); ``address``
    names a running Dask scheduler or Ray cluster instead. Raises :class:`ExecutorError` for
    an unknown kind, ``address`` with ``local``, ``jobs`` with ``address``, a missing extra or
    an unreachable address."""
    if kind not in EXECUTORS:
        raise ExecutorError(f"executor {kind!r}: expected one of {', '.join(EXECUTORS)}")
    if jobs is not None and jobs < 1:
        raise ExecutorError(f"jobs must be >= 1, got {jobs}")
    if address is not None and kind == "local":
        raise ExecutorError(
            f"address {address!r} applies to executor dask or ray, not local"
        )
    if address is not None and jobs is not None:
        raise ExecutorError(
            f"jobs={jobs} sizes a cluster started here; the cluster at {address!r} has its own "
            "workers (give one of the two)"
        )
    if kind == "local":
        yield _local(_workers(jobs))
    elif kind == "dask":
        with _dask(jobs, address) as run_all:
            yield run_all
    else:
        with _ray(jobs, address) as run_all:
            yield run_all


def _local(jobs: int) -> RunAll:
    def run_all(
        fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[tuple[Any, ...], Any]]:
        if jobs == 1 or len(calls) <= 1:
            for args in calls:
                yield args, fn(*args)
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=min(jobs, len(calls))) as pool:
            futs = {pool.submit(fn, *args): args for args in calls}
            for f in as_completed(futs):
                yield futs[f], f.result()

    return run_all


def _missing(kind: str, err: ImportError) -> ExecutorError:
    return ExecutorError(
        f"executor {kind} needs the optional extra: pip install 'kuramoto-v2x[{kind}]' "
        f"({err})"
    )


@contextmanager
def _dask(jobs: int | None, address: str | None) -> Iterator[RunAll]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as err:
        raise _missing("dask", err) from err
    cluster = None
    try:
        if address is None:
            cluster = LocalCluster(
                n_workers=_workers(jobs), threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None,
            )
            client = Client(cluster)
        else:
            if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
                raise ExecutorError(
                    f"address {address!r}: expected a Dask scheduler address such as "
                    "tcp://HOST:PORT"
                )
            client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as err:
        if cluster is not None:
            cluster.close()
        where = address or "a local cluster on 127.0.0.1"
        raise ExecutorError(f"executor dask: cannot connect to {where}: {err}") from err

    def run_all(
        fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[tuple[Any, ...], Any]]:
        futs = {client.submit(fn, *args, pure=False): args for args in calls}
        for f in as_completed(list(futs)):
            args = futs.pop(f)  # a taken result is released on the cluster
            yield args, f.result()
            f.release()

    try:
        yield run_all
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextmanager
def _ray(jobs: int | None, address: str | None) -> Iterator[RunAll]:
    try:
        import ray
    except ImportError as err:
        raise _missing("ray", err) from err
    started = not ray.is_initialized()
    if started:
        try:
            if address is None:
                ray.init(num_cpus=_workers(jobs), include_dashboard=False)
            else:
                ray.init(address=address)  # the cluster's own settings (no num_cpus)
        except (ConnectionError, OSError, TimeoutError) as err:
            raise ExecutorError(f"executor ray: cannot connect to {address}: {err}") from err

    def run_all(
        fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]]
    ) -> Iterator[tuple[tuple[Any, ...], Any]]:
        remote = ray.remote(num_cpus=1)(fn)
        refs = {remote.remote(*args): args for args in calls}
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)

    try:
        yield run_all
    finally:
        if started:
            ray.shutdown()
