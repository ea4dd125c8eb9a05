"""
ROS domains for the tests: every call of take() returns a domain in 1..101 that no other
caller in this session, no other test session and no graph run of the suite on this machine
holds (quad_sim.domains: an flock per domain, released when the process ends), so a test's
processes never meet those of another test, of an earlier test that left a participant
behind, or of a concurrent run.
"""

from quad_sim import domains

_HELD = {}  # domain -> its quad_sim.domains.Domain (kept: the lock lasts as long as the process)


def take():
    """Return a domain nobody else holds, and hold it for the rest of the session."""
    dom = domains.take()
    _HELD[dom.id] = dom
    return dom.id


_NAMED = {}


def named(key):
    """Return the domain of key (taken on first use): one domain per test or per purpose."""
    if key not in _NAMED:
        _NAMED[key] = take()
    return _NAMED[key]
