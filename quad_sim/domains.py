"""
ROS domains held machine-wide: take() returns a domain in FIRST..LAST (the range the ROS 2
documentation gives for Linux; higher domains put DDS ports into the ephemeral port range)
that no other process on this machine holds, so that the nodes of one graph run never meet
those of another: the suite's graph runs on a Dask worker (several at once on one machine, in
as many worker processes), the tests (test/domains.py) and anyone else taking a domain here.

A domain is held by an flock on LOCK_DIR/<domain>.lock for as long as its lock file is open
in some process: release() closes it, the end of the process does too. Hand the lock's file
descriptor to the processes of the run (quad_sim.graph.run_graph keep_fds): then a node left
running when its supervisor was killed keeps the domain held until it exits too.

The folder's name is the one the tests gave it when only they held domains: every holder on a
machine must use the same folder.
"""

import fcntl
import os
import tempfile

FIRST, LAST = 1, 101
LOCK_DIR = os.path.join(tempfile.gettempdir(), 'quad_bsmc_test_domains')


class DomainError(Exception):
    """No domain can be taken: str() is the one line to print."""


class Domain:
    """A ROS domain held by this process (id) until release()."""

    def __init__(self, domain_id, lock_file):
        """Keep the open, flocked lock file of domain_id."""
        self.id = domain_id
        self._lock = lock_file

    def fileno(self):
        """Return the lock's file descriptor (for processes that must hold the domain too)."""
        return self._lock.fileno()

    def release(self):
        """Let the domain go (once no process started with its descriptor holds it)."""
        if not self._lock.closed:
            self._lock.close()

    def __enter__(self):
        """Return self."""
        return self

    def __exit__(self, *exc):
        """release()."""
        self.release()


def take(start=None):
    """
    Return a Domain that no process on this machine holds, held by this one. Another lock
    of the same process is another holder too (flock locks open files, not processes), so
    threads of one process get distinct domains.

    :param start: the first domain to try (default: one from the process id, so that
        processes started together do not all try the same ones first)
    :raises DomainError: every domain is held, or LOCK_DIR cannot be written
    """
    try:
        os.makedirs(LOCK_DIR, exist_ok=True)
    except OSError as exc:
        raise DomainError(f'{LOCK_DIR}: cannot create the ROS domain locks folder: '
                          f'{exc.strerror or exc}') from None
    n = LAST - FIRST + 1
    first = (os.getpid() if start is None else start - FIRST) % n
    for i in range(n):
        dom = FIRST + (first + i) % n
        try:
            f = open(os.path.join(LOCK_DIR, f'{dom}.lock'), 'a')
        except OSError:
            continue    # a lock file of another user that this one cannot open: not ours
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return Domain(dom, f)
    raise DomainError(f'no free ROS domain in {FIRST}..{LAST} on this machine (every one is '
                      f'held: {LOCK_DIR})')
