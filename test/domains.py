"""
ROS domains for the tests: every call of take() returns a domain in 1..101 (the range the ROS 2
documentation gives for Linux; higher domains put DDS ports into the ephemeral port range)
that no other caller in this session, and no other test session on this machine, holds. A
domain is held by an flock on a file, released when the process ends, so a test's processes
never meet those of another test, of an earlier test that left a participant behind, or of a
concurrent run.
"""

import fcntl
import os
import tempfile

FIRST, LAST = 1, 101
LOCK_DIR = os.path.join(tempfile.gettempdir(), 'quad_bsmc_test_domains')
_HELD = {}  # domain -> open lock file (kept open: the lock lasts as long as the process)


def take():
    """Return a domain nobody else holds, and hold it for the rest of the session."""
    os.makedirs(LOCK_DIR, exist_ok=True)
    n = LAST - FIRST + 1
    start = os.getpid() % n
    for i in range(n):
        dom = FIRST + (start + i) % n
        if dom in _HELD:
            continue
        f = open(os.path.join(LOCK_DIR, f'{dom}.lock'), 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _HELD[dom] = f
        return dom
    raise RuntimeError(f'no free ROS domain in {FIRST}..{LAST} (all held by test sessions)')


_NAMED = {}


def named(key):
    """Return the domain of key (taken on first use): one domain per test or per purpose."""
    if key not in _NAMED:
        _NAMED[key] = take()
    return _NAMED[key]
