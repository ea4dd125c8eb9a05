"""
The engines that fly a sweep's chunks: this machine's cores (LocalEngine, a process pool: no
cluster to start) or a Dask cluster (DaskEngine: `dask scheduler` on one machine, `dask
worker` on the others, all from the same pinned install). Both run quad_bsmc.sweep.fly's
fly_chunk on chunks of cells, so a cell's numbers do not depend on the engine.

What goes to a worker: the chunk (the cells' Scenarios and controller parameters, the vehicle
and plant parameters of the client's config). What comes back: each cell's metrics and mass
estimate, and the worker's fingerprint, which must be the client's (checked on every worker
when the client connects, and on every chunk). A worker killed in the middle loses nothing:
the scheduler hands its chunks to another worker.
"""

import concurrent.futures
import math
import multiprocessing
import signal

from quad_bsmc.sweep import fly

CONNECT_TIMEOUT = 3.0   # [s] to reach the scheduler (the issue: one line within a few seconds)
WORKER_TIMEOUT = 10.0   # [s] for the scheduler to have at least one worker
CHUNKS_PER_SLOT = 4     # [-] chunks per worker thread: the last chunks balance the load
MAX_CHUNK = 32          # [cells] largest chunk of the automatic size


class EngineError(Exception):
    """The engine cannot run the sweep: str() is the one line to print."""


def chunk_size(n_cells, slots):
    """Return the cells per chunk: CHUNKS_PER_SLOT chunks per slot, 1..MAX_CHUNK cells."""
    return max(1, min(MAX_CHUNK, math.ceil(n_cells / (CHUNKS_PER_SLOT * max(1, slots)))))


def _ignore_sigint():
    # Ctrl-C is the client's to handle (a worker process dies with its pool)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalEngine:
    """This machine's cores: a pool of worker processes (spawned: each loads the numba cache
    once)."""

    def __init__(self, workers):
        """Start a pool of workers processes."""
        self.slots = int(workers)
        self.where = f'{self.slots} local processes'
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.slots, mp_context=multiprocessing.get_context('spawn'),
            initializer=_ignore_sigint)

    def submit(self, fn, *args):
        """Return the future of fn(*args) (fn importable by name, e.g. fly.fly_chunk)."""
        return self._pool.submit(fn, *args)

    def as_completed(self, futures):
        """Yield the futures as they complete."""
        return concurrent.futures.as_completed(futures)

    def close(self, cancel=False):
        """Stop the pool (cancel: the chunks not started are dropped)."""
        self._pool.shutdown(wait=True, cancel_futures=cancel)


class DaskEngine:
    """A Dask distributed cluster at a scheduler's address."""

    def __init__(self, address, connect_timeout=CONNECT_TIMEOUT,
                 worker_timeout=WORKER_TIMEOUT):
        """
        Connect to the scheduler and check every worker's fingerprint.

        :raises EngineError: scheduler unreachable, no worker, a worker of another install
        """
        from distributed import Client
        try:
            self.client = Client(address, timeout=connect_timeout, set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            raise EngineError(f'--scheduler {address}: cannot reach the scheduler '
                              f'({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})'
                              ) from None
        try:
            try:
                self.client.wait_for_workers(1, timeout=worker_timeout)
            except (TimeoutError, OSError):
                raise EngineError(f'--scheduler {address}: no worker joined within '
                                  f'{worker_timeout:g} s') from None
            check_fingerprints(self.client.run(fly.fingerprint), fly.fingerprint())
        except BaseException:
            self.client.close()
            raise
        self.slots = sum(self.client.nthreads().values())
        n = len(self.client.nthreads())
        self.where = f'{n} Dask worker{"s" if n != 1 else ""} ({self.slots} threads) at {address}'

    def submit(self, fn, *args):
        """Return the future of fn(*args) on the cluster (fn importable by name on the
        workers, e.g. fly.fly_chunk)."""
        return self.client.submit(fn, *args, pure=False)

    def as_completed(self, futures):
        """Yield the futures as they complete."""
        from distributed import as_completed
        return as_completed(futures, loop=self.client.loop)

    def close(self, cancel=False):
        """Disconnect (cancel: the chunks not done are cancelled first)."""
        self.client.close()


def check_fingerprints(workers, mine):
    """
    :param workers: {worker address: fingerprint}
    :raises EngineError: a worker whose fingerprint is not mine
    """
    other = {a: fp for a, fp in workers.items() if fp != mine}
    if other:
        addr, fp = sorted(other.items())[0]
        raise EngineError(f'worker {addr} runs {fp}, this client {mine}: install the same '
                          f'quad_bsmc on every machine ({len(other)} of {len(workers)} workers '
                          'differ)')


def check_result(res):
    """
    :param res: a task's result, with the 'fingerprint' of the worker that made it
    :raises EngineError: the fingerprint is not this client's
    """
    mine = fly.fingerprint()
    if res['fingerprint'] != mine:
        raise EngineError(f'a worker runs {res["fingerprint"]}, this client {mine}: '
                          'install the same quad_bsmc on every machine')


def run(jobs, engine, on_results, chunk=None):
    """
    Fly jobs (quad_bsmc.sweep.grid.Job) on an engine in chunks; call on_results(list of
    (job, metrics, estimate, wall [s])) as each chunk comes back, each job once.

    :param chunk: cells per chunk (None: chunk_size())
    :raises EngineError: a chunk came back from a worker of another install
    """
    veh, plant = fly.vehicle_and_plant()
    size = chunk or chunk_size(len(jobs), engine.slots)
    pending = {}
    for i in range(0, len(jobs), size):
        part = jobs[i:i + size]
        fut = engine.submit(fly.fly_chunk, {'vehicle': veh, 'plant': plant,
                             'cells': [(i + j, jb.scenario, jb.ctrl_params)
                                       for j, jb in enumerate(part)]})
        pending[fut] = i
    seen = set()
    for fut in engine.as_completed(list(pending)):
        res = fut.result()
        check_result(res)
        out = [(jobs[tag], m, e, wall) for tag, m, e, wall in res['results']
               if tag not in seen]
        seen.update(tag for tag, *_ in res['results'])
        on_results(out)
