"""
A Dask cluster on this machine made of real processes: `dask scheduler` and `dask worker`s
of this install, bound to 127.0.0.1, without dashboards (the benchmark of quad_sweep and its
tests). On real machines, start them by hand (README: Sweeps on a cluster).
"""

import json
import os
import subprocess
import sys
import time

DASK = os.path.join(os.path.dirname(sys.executable), 'dask')   # the install's own
START_TIMEOUT = 60.0   # [s] for the scheduler or a worker to come up


def wait_for(cond, what, timeout=START_TIMEOUT):
    """Return when cond() is true; raise TimeoutError naming what after timeout [s]."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    raise TimeoutError(f'{what}: not within {timeout:g} s')


def _json(path):
    try:
        with open(path, encoding='utf-8') as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


class LocalCluster:
    """A scheduler (address) and the workers started with worker(); stop() ends them all
    (by their pids)."""

    def __init__(self, folder):
        """Start the scheduler, its file and logs in folder; wait for its address."""
        self.folder, self.procs, self._logs = folder, [], []
        sf = os.path.join(folder, 'scheduler.json')
        self._start('scheduler', [DASK, 'scheduler', '--host', '127.0.0.1', '--port', '0',
                                  '--no-dashboard', '--scheduler-file', sf])
        try:
            wait_for(lambda: 'address' in _json(sf), 'the dask scheduler')
        except TimeoutError:
            self.stop()
            raise
        self.address = _json(sf)['address']

    def _start(self, name, argv, env=None):
        log = open(os.path.join(self.folder, f'{name}.log'), 'w')
        self._logs.append(log)
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, cwd=self.folder,
                             env=env or dict(os.environ))
        self.procs.append(p)
        return p

    def worker(self, name, nthreads=1, env=None):
        """
        Start a worker without a nanny (a SIGKILL is a real loss) and wait until the
        scheduler has it; return its Popen.

        :param env: its environment (default: this process's)
        """
        from distributed import Client
        p = self._start(name, [DASK, 'worker', self.address, '--host', '127.0.0.1',
                               '--nthreads', str(nthreads), '--no-nanny', '--no-dashboard',
                               '--name', name], env)
        with Client(self.address, timeout=START_TIMEOUT, set_as_default=False) as c:
            wait_for(lambda: p.poll() is not None or any(
                w.get('name') == name for w in c.scheduler_info()['workers'].values()),
                f'dask worker {name}')
        if p.poll() is not None:
            raise RuntimeError(f'dask worker {name} exited with {p.returncode} (see '
                               f'{self.folder}/{name}.log)')
        return p

    def stop(self):
        """
        Terminate every process started here: the workers, waited for, then the scheduler.
        (Terminated all at once, a worker whose scheduler closed while it was closing hung
        in its close until it was killed 20 s later: twice in one test module here.)
        """
        for group in (self.procs[1:], self.procs[:1]):   # procs[0] is the scheduler
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for log in self._logs:
            log.close()

    def __enter__(self):
        """Return self."""
        return self

    def __exit__(self, *exc):
        """stop()."""
        self.stop()
