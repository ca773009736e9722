"""Where a sweep's runs execute: a local process pool, or a Dask cluster (a LocalCluster of
single-threaded worker processes, or an existing scheduler)."""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import sys
from typing import Literal

from stereotrack.sim.errors import ConfigError, UsageError

ExecutorName = Literal["local", "dask"]
DASK_HINT = "install it: pip install 'stereotrack[dask]'"


PR_SET_PDEATHSIG = 1
"""Linux prctl(2) option: the signal a process gets when its parent dies."""


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: an idle worker ignores it, a running one stops its
    # run cleanly (runner installs its own handler) and reports it as interrupted.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A worker ends with the sweep: if the main process is killed (SIGKILL), the kernel sends
    # this worker SIGTERM instead of leaving it to run on, re-parented to init. Linux only.
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)


class LocalPool:
    """A process pool with the 'spawn' start method (PyBullet/OpenCV dislike fork)."""

    def __init__(self, workers: int) -> None:
        self._pool = cf.ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
        )

    def submit(self, fn, arg, key: str):
        return self._pool.submit(fn, arg)

    def as_completed(self, futures):
        return cf.as_completed(futures)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskPool:
    """Runs on ``distributed.Client(scheduler)``, or on a LocalCluster of single-threaded worker
    processes when no scheduler is given."""

    def __init__(self, workers: int, scheduler: str | None) -> None:
        try:
            import distributed  # optional (the [dask] extra), and slow to import
        except ImportError:
            msg = f"--executor dask: dask.distributed is not installed; {DASK_HINT}"
            raise UsageError(msg) from None
        self._distributed = distributed
        self._cluster = None
        if scheduler:
            self._client = distributed.Client(scheduler)
        else:
            import dask  # with distributed, above

            # dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers (and in this
            # process): it doubles the cost of a model-world run, which allocates many small
            # arrays. The sweep's runs hold little memory; keep glibc's default.
            with dask.config.set(
                {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
            ):
                self._cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                )
            self._client = distributed.Client(self._cluster)

    def submit(self, fn, arg, key: str):
        return self._client.submit(fn, arg, key=f"stereotrack-{key}-{os.getpid()}", pure=False)

    def as_completed(self, futures):
        return self._distributed.as_completed(futures)

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None):
    """``local`` (LocalPool) or ``dask`` (DaskPool)."""
    if kind == "dask":
        return DaskPool(workers, scheduler)
    if kind != "local":
        raise ConfigError(f"--executor: 'local' or 'dask', got {kind!r}")
    if scheduler:
        raise ConfigError("--scheduler: only with --executor dask")
    return LocalPool(workers)
