"""Where runs execute: a local process pool or a Dask distributed cluster.

Both offer the same four operations to the campaign engine — ``submit(task)``, ``wait(futures,
timeout)``, ``slots`` (how many runs can execute at once) and ``close()`` — and both run the
same function, :func:`softfmu.campaign.worker.execute`; nothing else in a campaign differs.
A failure of the executor itself (a killed pool process, a lost Dask worker) surfaces as
``future.result()`` raising one of ``lost_errors``; the engine then runs that task again.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import ParameterError
from .worker import execute

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _init_pool_worker() -> None:
    """A pool process ignores Ctrl-C (the coordinator handles it) and dies with the coordinator."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class LocalPool:
    """``workers`` processes on this machine (spawned, long-lived: one task after another)."""

    lost_errors: tuple[type[BaseException], ...] = (BrokenProcessPool, cf.CancelledError)

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
            raise ParameterError(f"--workers must be a whole number >= 1, got {workers}.")
        self.slots = int(workers or os.cpu_count() or 1)
        self.generation = 0
        self._pool = self._new()
        self.description = f"local pool of {self.slots} process{'es' if self.slots > 1 else ''}"

    def _new(self) -> cf.ProcessPoolExecutor:
        for var in _THREAD_VARS:  # one core per run: no BLAS/OpenMP thread pools fighting over them
            os.environ.setdefault(var, "1")
        return cf.ProcessPoolExecutor(
            self.slots, mp_context=multiprocessing.get_context("spawn"), initializer=_init_pool_worker
        )

    def submit(self, task: dict[str, Any]) -> Any:
        try:
            fut = self._pool.submit(execute, task)
        except BrokenProcessPool:  # broke after the last wait: replace it now (its futures,
            self._replace()  # of the old generation, still fail as lost and are resubmitted)
            fut = self._pool.submit(execute, task)
        fut.generation = self.generation  # type: ignore[attr-defined]
        return fut

    def wait(self, futures: list[Any], timeout: float) -> set[Any]:
        done, _ = cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return set(done)

    def lost(self, future: Any) -> None:
        """A future failed with a lost error: replace a broken pool (once per breakage)."""
        if getattr(future, "generation", self.generation) == self.generation:
            self._replace()

    def _replace(self) -> None:
        self._kill()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self.generation += 1
        self._pool = self._new()

    def pids(self) -> list[int]:
        return [p.pid for p in (getattr(self._pool, "_processes", None) or {}).values() if p.pid]

    def _kill(self) -> None:
        for p in list((getattr(self._pool, "_processes", None) or {}).values()):
            try:
                p.kill()
            except (OSError, AttributeError):
                pass

    def cancel(self, futures: list[Any]) -> None:
        for f in futures:
            f.cancel()

    def close(self, abort: bool = False) -> None:
        if abort:
            self._kill()
            self._pool.shutdown(wait=False, cancel_futures=True)
        else:
            self._pool.shutdown(wait=True)


class DaskPool:
    """The workers of a running ``dask.distributed`` scheduler at ``address``."""

    def __init__(self, address: str, connect_timeout: float = 30.0) -> None:
        try:
            from distributed import CancelledError, Client, KilledWorker
        except ImportError as exc:
            from ..errors import ParameterError

            raise ParameterError(
                "--scheduler needs dask.distributed: pip install 'softfmu[cluster]'."
            ) from exc

        self.lost_errors = (KilledWorker, CancelledError, cf.CancelledError, OSError, TimeoutError)
        try:
            self.client = Client(address, timeout=connect_timeout)
        except (OSError, TimeoutError) as exc:
            from ..errors import ParameterError

            why = str(exc).rstrip(".")
            raise ParameterError(f"Cannot reach the Dask scheduler at {address!r}: {why}.") from exc
        threads = sum(self.client.nthreads().values())
        if threads < 1:
            self.client.wait_for_workers(1, timeout=connect_timeout)
            threads = sum(self.client.nthreads().values())
        self.slots = max(1, int(threads))
        self._n = 0
        self.description = f"Dask scheduler {address} ({self.slots} worker threads)"

    def submit(self, task: dict[str, Any]) -> Any:
        self._n += 1
        return self.client.submit(execute, task, key=f"softfmu-run-{task['index']}-{self._n}", pure=False)

    def wait(self, futures: list[Any], timeout: float) -> set[Any]:
        from distributed import wait
        from distributed.utils import TimeoutError as DaskTimeout

        try:
            done, _ = wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except (TimeoutError, DaskTimeout):
            return set()
        return set(done)

    def lost(self, future: Any) -> None:
        pass  # the scheduler reschedules lost work itself; the engine resubmits what it gave up

    def cancel(self, futures: list[Any]) -> None:
        if futures:
            self.client.cancel(futures)

    def close(self, abort: bool = False) -> None:
        self.client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> LocalPool | DaskPool:
    return DaskPool(scheduler) if scheduler else LocalPool(workers)
