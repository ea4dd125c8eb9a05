"""quad_bringup --suite NAME --scheduler ADDRESS on a real Dask cluster on localhost (a `dask
scheduler` and two `dask worker` processes of this install, quad_bsmc.sweep.cluster): the graph
runs fly on the workers, each in a ROS domain of its own (quad_sim.domains), and their bags
come back to the client; the report's metrics are those of the same suite flown here, to the
last bit, and every bag that came back keeps the bag contract and holds what the local one
holds. The in-process suite's robustness map goes through the same cluster with the same
numbers. A worker killed while it flies: the run flies again on another, its bag whole. An
unreachable scheduler, and --scheduler where it does not apply, are one line and
exit 2 before anything flies."""

import json
import os
import subprocess
import sys

import pytest

from bag_checks import bag_dirs, check_bag
from quad_bsmc.suite import remote
from quad_bsmc.sweep.cluster import DASK, LocalCluster, wait_for

RUNS = ['compare_smc', 'noise_bsmc']   # a law of its own; odometry noise (/ground_truth)
SUITE = ['--suite', 'paper', '--only', ','.join(RUNS), '--duration', '2', '--no-figures']
TIMEOUT = 600.0   # [s] for a whole command (two 2 s graph runs, on a loaded machine)

pytestmark = pytest.mark.skipif(not os.path.exists(DASK), reason='dask is not installed')


def _bringup(args, timeout=TIMEOUT):
    return subprocess.run([sys.executable, '-P', '-m', 'quad_bsmc.apps.bringup'] + args,
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def _runs(out):
    doc = json.loads((out / 'results.json').read_text())
    return doc['meta'], {r['label']: r for r in doc['runs']}


def test_the_graph_suite_on_two_workers_gives_the_local_report(cluster, tmp_path):
    """The two runs on the cluster and the same two here: every metric equal to the last bit,
    the agreement with in-process the same; each bag came back whole to where a local run
    puts it, keeps the bag contract and has the local bag's topics and per-step counts;
    nothing half written is left in the bag folder."""
    import domains
    d = _bringup(SUITE + ['--out', str(tmp_path / 'd'), '--bag-dir', str(tmp_path / 'dbags'),
                          '--scheduler', cluster.address])
    assert d.returncode == 0, d.stderr[-3000:]
    assert 'runs on 2 Dask workers (2 threads)' in d.stderr
    for label in RUNS:
        assert f'{label}: flown on ' in d.stderr
    lo = _bringup(SUITE + ['--out', str(tmp_path / 'l'), '--bag-dir', str(tmp_path / 'lbags'),
                           '--domain-id', str(domains.take())])
    assert lo.returncode == 0, lo.stderr[-3000:]
    dmeta, druns = _runs(tmp_path / 'd')
    lmeta, lruns = _runs(tmp_path / 'l')
    assert list(druns) == list(lruns) == RUNS
    for label in RUNS:
        assert druns[label]['mode'] == 'graph'
        assert druns[label]['metrics'] == lruns[label]['metrics'], label
        assert druns[label]['agreement'] == lruns[label]['agreement'] <= 1e-6
    assert dmeta['cluster'].startswith('2 Dask workers') and lmeta['cluster'] is None
    assert 'on a worker of the Dask cluster' in (tmp_path / 'd' / 'README.md').read_text()
    dbags, lbags = bag_dirs(str(tmp_path / 'dbags')), bag_dirs(str(tmp_path / 'lbags'))
    assert [os.path.basename(b) for b in dbags] == [os.path.basename(b) for b in lbags] \
        == sorted(RUNS)
    assert os.path.dirname(dbags[0]) == dmeta['bag_root']
    for db, lb in zip(dbags, lbags):
        assert sorted(os.listdir(db)) == sorted(os.listdir(lb))
        # /parameter_events: the declarations at start-up, recorded or not as the recorder
        # matched each node's publisher (0 or 179 in two local runs here), no per-step topic
        counts, local = (
            {t: n for t, n in check_bag(b).items() if t != '/parameter_events'}
            for b in (db, lb))
        assert counts == local and counts['/clock'] > 0
    assert not [n for n in os.listdir(dmeta['bag_root']) if n.startswith(remote.INCOMING)]


def test_the_in_process_robustness_map_on_the_cluster_is_the_local_one(cluster, tmp_path):
    """--in-process --scheduler: runs of the map group (every 70th of its 560: each law and
    mass, other winds) fly on the workers (quad_sweep's engine), every run's metrics equal to
    the last bit to those flown on this machine's cores."""
    from quad_sim.scenarios import load_suite
    labels = [it.label for it in load_suite('beyond') if it.group == 'map'][::70]
    args = ['--suite', 'beyond', '--only', ','.join(labels), '--duration', '0.5',
            '--in-process', '--no-figures']
    d = _bringup(args + ['--out', str(tmp_path / 'd'), '--scheduler', cluster.address])
    assert d.returncode == 0, d.stderr[-3000:]
    assert '(sweep)' in d.stderr   # the map's runs went through the engine
    lo = _bringup(args + ['--out', str(tmp_path / 'l')])
    assert lo.returncode == 0, lo.stderr[-3000:]
    (_, druns), (_, lruns) = _runs(tmp_path / 'd'), _runs(tmp_path / 'l')
    assert list(druns) == list(lruns) == labels and len(labels) == 8
    assert all(druns[k]['metrics'] == lruns[k]['metrics'] for k in druns)


def _children(pid):
    out = []
    try:
        for t in os.listdir(f'/proc/{pid}/task'):
            with open(f'/proc/{pid}/task/{t}/children', encoding='ascii') as f:
                out += [int(x) for x in f.read().split()]
    except OSError:
        pass
    return out


def _run_folder(pids):
    """Return the temporary folder of the graph run whose nodes are pids (their
    --params-file is in it), or None."""
    for pid in pids:
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                argv = f.read().decode(errors='replace').split('\0')
        except OSError:
            continue
        if '--params-file' in argv:
            return os.path.dirname(argv[argv.index('--params-file') + 1])
    return None


def _bag_bytes(folder):
    bag = os.path.join(folder, 'compare_smc')
    try:
        return sum(os.path.getsize(os.path.join(bag, n)) for n in os.listdir(bag)
                   if n.endswith('.mcap'))
    except OSError:
        return 0


def test_a_worker_killed_while_it_flies_loses_nothing(tmp_path):
    """The only worker is SIGKILLed while its run's bag grows; a worker started then flies
    the run again from the start: the bag that comes back is whole (the contract, one
    message per step flown, every step of the run) and its metrics agree with in-process."""
    import shutil
    import signal
    import yaml
    c = LocalCluster(str(tmp_path))
    nodes, folder, victim = [], None, None
    try:
        victim = c.worker('victim')
        p = subprocess.Popen([sys.executable, '-P', '-m', 'quad_bsmc.apps.bringup', '--suite',
                              'paper', '--only', 'compare_smc', '--duration', '10',
                              '--no-figures', '--out', str(tmp_path / 'k'), '--bag-dir',
                              str(tmp_path / 'bags'), '--scheduler', c.address],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: _run_folder(_children(victim.pid)) or p.poll() is not None,
                 'the run started on the victim', TIMEOUT)
        folder = _run_folder(_children(victim.pid))
        wait_for(lambda: _bag_bytes(folder) > 200e3 or p.poll() is not None,
                 'the bag growing on the victim', TIMEOUT)
        assert p.poll() is None, p.communicate()
        # every node flies by now: taken when the run had started, the list missed the
        # controller and the trajectory generator, which outlived the test (found alive
        # 55 min after two proof runs)
        nodes = _children(victim.pid)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=60)
        c.worker('w')
        _, err = p.communicate(timeout=TIMEOUT)
        assert p.returncode == 0, err[-3000:]
        assert err.count('compare_smc: flown on ') == 1
    finally:
        if victim is not None and victim.poll() is None:
            nodes = _children(victim.pid)   # failed before the SIGKILL: its nodes now
        c.stop()
        for pid in nodes:   # the killed attempt's nodes, if still there (and still them)
            if folder and _run_folder([pid]) == folder:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except OSError:
                    pass
        if folder:
            shutil.rmtree(folder, ignore_errors=True)
    meta, runs = _runs(tmp_path / 'k')
    bag = os.path.join(meta['bag_root'], 'compare_smc')
    counts = check_bag(bag)
    with open(os.path.join(bag, 'run_info.yaml'), encoding='utf-8') as f:
        steps = yaml.safe_load(f)['steps']
    assert counts['/clock'] == steps and steps * 1e-3 == pytest.approx(10.0, abs=2e-3)  # dt 1 ms
    assert runs['compare_smc']['metrics']['duration_s'] == pytest.approx(10.0, abs=2e-3)
    assert runs['compare_smc']['agreement'] <= 1e-6


@pytest.mark.parametrize('extra, first', [
    (SUITE + ['--scheduler', 'tcp://127.0.0.1:9'],
     'quad_bringup: --scheduler tcp://127.0.0.1:9: cannot reach the scheduler'),
    (['--scheduler', 'tcp://127.0.0.1:9'], 'quad_bringup: --scheduler: needs --suite NAME'),
    (SUITE + ['--scheduler', 'tcp://127.0.0.1:9', '--domain-id', '7'],
     'quad_bringup: --domain-id: does not apply with --scheduler'),
])
def test_scheduler_errors_are_one_line_and_exit_2_before_anything_flies(tmp_path, extra,
                                                                        first):
    """Nothing listens at the address (or --scheduler does not apply): one line, exit 2, no
    report and no bag folder."""
    p = _bringup(extra + ['--out', str(tmp_path / 'out'), '--bag-dir', str(tmp_path / 'b')],
                 timeout=120)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1, p.stderr
    assert err[0].startswith(first)
    assert not (tmp_path / 'out').exists() and not (tmp_path / 'b').exists()
