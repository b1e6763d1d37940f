"""Dask distributed back end of :mod:`flexjoint.execution` (internal; imports distributed).

Imported only when a Dask target is used, so the base install does not need
``flexjoint[distributed]``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import dask
from distributed import Client, LocalCluster, as_completed
from distributed.diagnostics.plugin import WorkerPlugin

from .errors import ConfigError, ExecutionError, FlexjointError
from .execution import (
    Chunk,
    ChunkTask,
    Target,
    new_run_id,
    prepare_worker,
    run_call,
    run_chunk,
    warm_up,
    wrap_task_error,
)

#: Name under which the worker plugin is registered.
PLUGIN_NAME = "flexjoint-setup"
#: Chunk inputs travel inside the task; Dask's warning about large task graphs (10 MB) is
#: about repeated data, which a chunk does not have.
_CONFIG = {"distributed.admin.large-graph-warning-threshold": "4GiB"}
_CLOSE_TIMEOUT_S = 20.0


class WorkerSetup(WorkerPlugin):
    """On every worker, when it connects: same environment as the client, then the warm-up.

    The check and the compile (or the load from Numba's cache, under a per-machine lock)
    run in a thread, so the worker keeps answering the scheduler meanwhile; the worker
    takes no task before its plugins are set up.
    """

    name = PLUGIN_NAME

    def __init__(self, signature: tuple[tuple[str, str], ...], ignore_sigint: bool = False) -> None:
        self.signature = signature
        self.ignore_sigint = ignore_sigint

    async def setup(self, worker: Any) -> None:
        if self.ignore_sigint and threading.current_thread() is threading.main_thread():
            # Workers of a LocalCluster share the terminal's process group: Ctrl-C is for the
            # client, which cancels the tasks and shuts the cluster down.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        await asyncio.to_thread(prepare_worker, self.signature, str(worker.address))


class Backend:
    """A Dask client (and the LocalCluster it started) for :class:`flexjoint.execution.Executor`."""

    def __init__(self, target: Target, connect_timeout: float, worker_timeout: float) -> None:
        self.target = target
        self.connect_timeout = connect_timeout
        self.worker_timeout = worker_timeout
        self.cluster: Any = None
        self.client: Any = None

    @property
    def address(self) -> str:
        if self.target.kind == "address":
            return self.target.address
        with contextlib.suppress(Exception):
            return str(self.client.scheduler.address)
        return str(self.target)

    def start(self, signature: tuple[tuple[str, str], ...]) -> None:
        kind = self.target.kind
        if kind == "local":
            # Compile here first (or load from the cache): the workers then only read the cache.
            warm_up()
            try:
                self.cluster = LocalCluster(
                    n_workers=self.target.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    scheduler_port=0, dashboard_address=None, silence_logs=logging.ERROR,
                    # No dashboard; the scheduler's small HTTP server (health, metrics) on a free
                    # loopback port, not on 8787 of every interface.
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                )
                self.client = Client(self.cluster, set_as_default=False, timeout=self.connect_timeout)
            except Exception as exc:  # e.g. no port, no memory, processes cannot start
                raise ExecutionError(
                    f"could not start a local Dask cluster of {self.target.workers} workers: "
                    f"{type(exc).__name__}: {exc}"
                ) from None
        elif kind == "address":
            try:
                self.client = Client(self.target.address, timeout=self.connect_timeout, set_as_default=False)
            except OSError:
                a = self.target.address
                raise ConfigError(
                    f"cannot reach a Dask scheduler at {a} (no answer within {self.connect_timeout:g} s); "
                    f"start one there with 'dask scheduler' and its workers with 'dask worker {a}', "
                    "fix the address, or use --scheduler local:N"
                ) from None
        else:
            self.client = self.target.client
        try:
            self.client.wait_for_workers(1, timeout=self.worker_timeout)
        except (TimeoutError, asyncio.TimeoutError):
            raise ConfigError(
                f"no Dask worker joined the scheduler at {self.address} within {self.worker_timeout:g} s; "
                f"start workers with 'dask worker {self.address}'"
            ) from None
        try:
            self.client.register_plugin(WorkerSetup(signature, ignore_sigint=kind == "local"), name=PLUGIN_NAME)
        except FlexjointError:
            raise
        except Exception as exc:  # e.g. a worker without flexjoint cannot load the plugin
            raise ConfigError(
                f"setting up the Dask workers of {self.address} failed ({type(exc).__name__}: {exc}); "
                "install the same flexjoint as the client's on every worker"
            ) from None

    def slots(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def _cancel(self, futures: Sequence[Any]) -> None:
        live = [f for f in futures if not f.done()]
        if live:
            with contextlib.suppress(Exception):
                self.client.cancel(live)

    def run_chunks(self, pieces: deque[tuple[int, int]], make: Callable[[int, int], ChunkTask],
                   window: int) -> Iterator[Chunk]:
        """Submit chunks with at most ``window`` in flight; yield each as it finishes."""
        run = new_run_id()
        done_or_not = as_completed(loop=self.client.loop)
        spans: dict[str, tuple[int, int]] = {}
        futures: list[Any] = []

        def submit() -> None:
            a, b = pieces.popleft()
            with dask.config.set(_CONFIG):
                fut = self.client.submit(run_chunk, make(a, b), key=f"flexjoint-chunk-{run}-{a}-{b}", pure=False)
            spans[fut.key] = (a, b)
            futures.append(fut)
            done_or_not.add(fut)

        try:
            while pieces and done_or_not.count() < window:
                submit()
            for fut in done_or_not:
                a, b = spans[fut.key]
                try:
                    chunk = fut.result()
                except Exception as exc:
                    raise wrap_task_error(exc, f"the chunk of episodes {a} … {b - 1}") from None
                fut.release()
                yield chunk
                while pieces and done_or_not.count() < window:
                    submit()
        finally:
            self._cancel(futures)

    def run_calls(self, calls: list[Callable[[], Any]], signature: tuple[tuple[str, str], ...]
                  ) -> Iterator[tuple[int, Any]]:
        run = new_run_id()
        futures = [self.client.submit(run_call, call, signature, key=f"flexjoint-task-{run}-{i}", pure=False)
                   for i, call in enumerate(calls)]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = index[fut.key]
                try:
                    result = fut.result()
                except Exception as exc:
                    raise wrap_task_error(exc, f"task {i}") from None
                fut.release()
                yield i, result
        finally:
            self._cancel(futures)

    def close(self) -> None:
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        if client is not None and self.target.kind != "client":
            with contextlib.suppress(Exception):
                client.close(timeout=_CLOSE_TIMEOUT_S)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=_CLOSE_TIMEOUT_S)
