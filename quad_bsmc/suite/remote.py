"""
The suite's graph runs on a Dask cluster (quad_bringup --suite NAME --scheduler ADDRESS),
through quad_bsmc.sweep.engine's DaskEngine (the connection, the fingerprint check).

What goes to a worker: one run per task, as the client made it: each node's parameters and
what run_info.yaml records (quad_bsmc.suite.runner.graph_job), and the bag's name. On the
worker (fly_graph), the run takes a ROS domain no other process of that machine holds
(quad_sim.domains; its lock is inherited by the nodes), keeps discovery on that machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, no static peers) and flies the four-process graph
(quad_sim.graph.run_graph) into a temporary folder of its own. What comes back: the bag's
files (bytes; the folder on the worker is removed), the graph's exit code and message, the
run's wall time, the worker's host, domain and fingerprint. The client writes the files under
the report's bag folder where a local graph run puts its bag (write_bag: in full or not at
all), and measures the bag there exactly as after a local run.

One graph run at a time per worker process (ONE_AT_A_TIME): a run is four processes busy
with each other, so start one single-thread worker per graph run a machine should fly at
once. A worker killed in the middle: the scheduler gives its run to another worker, which
flies it whole from the start in a folder of its own; nothing of the lost attempt reaches
the client.
"""

import importlib.util
import os
import shutil
import socket
import tempfile
import threading
import time

from quad_bsmc.sweep import engine, fly

TMP_PREFIX = 'quad_bsmc_graph_run_'   # the worker's folder of one run (removed after it)
INCOMING = '.incoming-'                # a bag being written by the client (then renamed)
ONE_AT_A_TIME = threading.Lock()       # one graph run per worker process


def worker_problem():
    """
    Return what keeps this machine from flying a graph run (one line), or None: rclpy not
    installed, no folder for the ROS logs, no folder for the domain locks.
    """
    from quad_sim import domains, graph
    if importlib.util.find_spec('rclpy') is None:
        return 'rclpy is not installed (ROS 2 Jazzy: make setup)'
    env = graph.node_env(localhost=True)
    logs = env.get('ROS_LOG_DIR') or os.path.join(
        env.get('ROS_HOME') or os.path.join(env.get('HOME', ''), '.ros'), 'log')
    for what, folder in (('the ROS logs', logs), ('the ROS domain locks', domains.LOCK_DIR)):
        try:
            os.makedirs(folder, exist_ok=True)
            fd, probe = tempfile.mkstemp(dir=folder, prefix='.quad_bsmc_probe_')
            os.close(fd)
            os.remove(probe)
        except OSError as exc:
            return f'{folder}: cannot write {what}: {exc.strerror or exc}'
    return None


def check_workers(eng):
    """
    :param eng: a quad_bsmc.sweep.engine.DaskEngine
    :raises engine.EngineError: a worker that cannot fly a graph run (the first, named)
    """
    bad = {a: why for a, why in eng.client.run(worker_problem).items() if why}
    if bad:
        addr, why = sorted(bad.items())[0]
        raise engine.EngineError(f'worker {addr} cannot fly the graph: {why} ({len(bad)} of '
                                 f'{len(eng.client.nthreads())} workers)')


def _files(folder):
    out = {}
    for dirpath, _, names in os.walk(folder):
        for n in names:
            path = os.path.join(dirpath, n)
            with open(path, 'rb') as f:
                out[os.path.relpath(path, folder)] = f.read()
    return out


def fly_graph(job):
    """
    On a worker: fly one graph run (job: 'name', 'run', 'params'); return its outcome (the
    module docstring), 'files' None if no bag was made.
    """
    from quad_sim import domains, graph
    with ONE_AT_A_TIME:
        t0 = time.monotonic()
        with domains.take() as dom:
            tmp = tempfile.mkdtemp(prefix=TMP_PREFIX)
            try:
                bag = os.path.join(tmp, job['name'])
                code, message, _ = graph.run_graph(job['run'], job['params'], bag, dom.id,
                                                   quiet=True, keep_fds=(dom.fileno(),),
                                                   localhost=True)
                files = _files(bag) if os.path.isdir(bag) else None
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        return {'fingerprint': fly.fingerprint(), 'code': code, 'message': message,
                'files': files, 'wall': time.monotonic() - t0, 'host': socket.gethostname(),
                'domain': dom.id}


def write_bag(bag_path, files):
    """Write a bag's files (relative path -> bytes) as the folder bag_path, whole or not at
    all (written beside it, then renamed)."""
    parent, name = os.path.split(bag_path)
    part = os.path.join(parent, INCOMING + name)
    shutil.rmtree(part, ignore_errors=True)
    for rel, data in files.items():
        path = os.path.join(part, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'wb') as f:
            f.write(data)
    os.replace(part, bag_path)


def fly_all(jobs, eng, bag_root, say):
    """
    Fly graph jobs ({label: job}) on the cluster, each bag written to bag_root/<job name> as
    it comes back; return {label: wall time of its run on the worker [s]}.

    :raises RuntimeError: a run failed (the others are cancelled by the caller's close)
    :raises engine.EngineError: a run came back from a worker of another install
    """
    from quad_sim.cli import EXIT_DIVERGED, EXIT_OK
    os.makedirs(bag_root, exist_ok=True)
    futures = {eng.submit(fly_graph, job): label for label, job in jobs.items()}
    walls = {}
    for fut in eng.as_completed(list(futures)):
        label = futures[fut]
        try:
            res = fut.result()
        except Exception as exc:  # noqa: B902  (raised on the worker: the run, named)
            raise RuntimeError(f'{label}: graph run failed on a worker: '
                               f'{type(exc).__name__}: {exc}') from None
        engine.check_result(res)
        if res['code'] not in (EXIT_OK, EXIT_DIVERGED) or res['files'] is None:
            raise RuntimeError(f'{label}: graph run failed on {res["host"]} (exit '
                               f'{res["code"]}): {res["message"]}')
        bag = os.path.join(bag_root, jobs[label]['name'])
        write_bag(bag, res['files'])
        walls[label] = res['wall']
        say(f'{label}: flown on {res["host"]} (ROS domain {res["domain"]}) in '
            f'{res["wall"]:.1f} s, bag {bag} ({sum(map(len, res["files"].values())) / 1e6:.1f}'
            ' MB)')
    return walls
