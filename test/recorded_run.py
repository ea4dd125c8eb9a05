"""
One short run through the four-process graph, recorded once per test session.

Test modules that need a real bag (replay, analysis) share it through recorded_run(), so the
graph is flown only once however many of them run.
"""

import os
import subprocess
import sys

DURATION = 1.0
_CACHE = {}


def recorded_run(tmp_path_factory):
    """Return the bag directory of a DURATION s circle flown by quad_bringup (made once)."""
    if 'bag' not in _CACHE:
        tmp = tmp_path_factory.mktemp('recorded')
        cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', 'circle',
               '--duration', str(DURATION), '--bag-dir', str(tmp), '--bag-name', 'run',
               '--json', '--quiet', '--domain-id', str(fresh_domain())]
        res = subprocess.run(cmd, env=dict(os.environ), capture_output=True, text=True,
                             timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        from bag_checks import check_bag
        check_bag(tmp / 'run')
        _CACHE['bag'] = tmp / 'run'
    return _CACHE['bag']


def fresh_domain():
    """Return a ROS domain nobody else uses (domains.py), for a clean graph."""
    import domains
    return domains.take()


def stop(proc, timeout=10.0):
    """SIGINT a process started with start_new_session=True, SIGKILL it if it stays."""
    import signal
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=timeout)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=timeout)
    return proc.returncode
