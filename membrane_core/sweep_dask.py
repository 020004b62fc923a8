"""Sweeps on dask.distributed: one task per grid point, each depending on the previous
point of its chain; worker loss and a cluster without workers end the sweep with one line
(ClusterError) and the rows kept (docs/sweep.md, Parallel runs)."""
from __future__ import annotations

import os
import time
import uuid
from typing import Callable

from .io.case_schema import CaseError
from .io.outputs import one_line

#: seconds a dask sweep waits with no worker before it gives up (--worker-timeout)
WORKER_TIMEOUT = 60.0


class ClusterError(RuntimeError):
    """The dask cluster stopped solving (workers died or left); one line."""


def run_on_dask(case, overrides, keys, todo, emit, workers, scheduler, want_vtu=False, rigid=False,
              worker_timeout: float = WORKER_TIMEOUT, *, task: Callable) -> None:
    """Solve the chains ``todo`` ([(points, prev)]) on dask: ``task(case, overrides, keys,
    point, prev, want_vtu, rigid)`` per point, each depending on the previous point of its
    chain; results go to ``emit`` as they complete. Raises ClusterError when workers die
    or none is there for ``worker_timeout`` seconds."""
    try:
        from distributed import Client, LocalCluster, wait
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise CaseError("--workers/--scheduler need dask.distributed: pip install 'membrane-wing[dist]'") from None
    import logging

    cluster = None
    try:
        if workers is not None:
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                if os.path.isfile(scheduler):
                    client = Client(scheduler_file=scheduler, timeout="20s")
                else:
                    client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise CaseError(f"--scheduler {scheduler}: cannot connect ({one_line(exc)})") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    futures = []
    token = uuid.uuid4().hex[:12]
    where = f"--scheduler {scheduler}" if scheduler else f"the local cluster of {workers} workers"
    try:
        for chain, prev in todo:
            for p in chain:
                prev = client.submit(task, case, list(overrides), keys, p, prev, want_vtu, rigid, pure=False,
                                     key=f"membrane-sweep-{token}-{p.index}")
                futures.append(prev)
        index_of = {f.key: int(f.key.rsplit("-", 1)[1]) for f in futures}
        pending = set(futures)
        idle_since = None
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for fut in sorted(done, key=lambda f: index_of[f.key]):
                try:
                    emit(fut.result())
                except KilledWorker as exc:
                    raise ClusterError(f"{where}: a worker died while solving grid point {index_of[fut.key]}, "
                                       f"and dask gave up after its retries ({one_line(exc)}); out of memory? the "
                                       "rows solved so far are kept: continue with --resume") from None
                except (FutureCancelledError, OSError) as exc:
                    raise ClusterError(f"{where}: lost grid point {index_of[fut.key]} ({type(exc).__name__}: "
                                       f"{one_line(exc)}); the rows solved so far are kept: continue with "
                                       "--resume") from None
                fut.release()
            if done:
                idle_since = None
                continue
            try:
                n_workers = len(client.scheduler_info().get("workers", {}))
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"{where}: lost the scheduler ({type(exc).__name__}: {one_line(exc)}), with "
                                   f"{len(pending)} points still to solve; continue with --resume") from None
            if n_workers:
                idle_since = None
            elif idle_since is None:
                idle_since = time.monotonic()
            elif time.monotonic() - idle_since > worker_timeout:
                raise ClusterError(f"{where}: no dask worker for {worker_timeout:g} s, with {len(pending)} points "
                                   "still to solve; start workers (dask worker ADDRESS) and continue with --resume, "
                                   "or raise --worker-timeout")
    finally:  # closing the client releases (and so cancels) the tasks still pending
        futures.clear()
        client.close()
        if cluster is not None:
            cluster.close()
