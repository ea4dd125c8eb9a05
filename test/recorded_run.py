"""
One short run through the four-process graph, recorded once per test session.

Test modules that need a real bag (replay, analysis) share it through recorded_run(), so the
graph is flown only once however many of them run. Beside it, the small ROS helpers the
node tests share: fresh_domain(), stop(), served_node(), quad_param_process().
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


def served_node(make_node, target, client_name):
    """
    Yield (node, client): the node make_node(context=ctx) builds, in a private context on a
    domain of its own, and a quad_param ParamClient (named client_name) to its parameter
    services at target, both on one executor; torn down afterwards. Use as a fixture body:
    `yield from served_node(...)`.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from quad_sim import param_services as param_cli
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    node = make_node(context=ctx)
    me = rclpy.create_node(client_name, context=ctx, start_parameter_services=False)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(me)
    client = param_cli.ParamClient(me, ex, target, timeout=10.0)
    client.wait(param_cli.ParamClient.SERVICES)
    yield node, client
    ex.shutdown()
    me.destroy_node()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


# quad_param in a process that reports, as its last line on stderr, whether it loaded rclpy or
# yaml (through a graph's parameter relay it loads neither: it starts no DDS participant, and
# takes as little CPU as it can from a real-time flight)
_REPORT_RCLPY = ('import sys\n'
                 'from quad_sim.apps import param\n'
                 'rc = param.main(sys.argv[1:])\n'
                 'sys.stdout.flush()\n'
                 'got = [m for m in ("rclpy", "yaml") if m in sys.modules]\n'
                 'print("loaded " + ",".join(got) if got else "loaded none", file=sys.stderr)\n'
                 'sys.exit(rc)\n')


def quad_param_process(*argv, cwd=None, env=None):
    """Run quad_param argv in a process of its own; return (exit code, stdout, the stderr
    lines but the last, 'loaded none' or 'loaded rclpy,yaml' (what it loaded of the two))."""
    res = subprocess.run([sys.executable, '-c', _REPORT_RCLPY, *argv], capture_output=True,
                         text=True, timeout=120, env=dict(os.environ if env is None else env),
                         cwd=cwd)
    lines = res.stderr.strip().splitlines()
    return res.returncode, res.stdout, lines[:-1], lines[-1] if lines else ''
