"""quad_sweep on a real Dask cluster on localhost: a `dask scheduler` and two `dask worker`
processes of this install (bound to 127.0.0.1, no dashboard). The distributed rows equal the
local ones bit for bit; a worker killed with SIGKILL in the middle loses nothing and repeats
nothing; a worker of another install is refused with one line; an unreachable scheduler is one
line and exit 2."""

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

from quad_bsmc.apps import sweep as app
from quad_bsmc.sweep import fly, grid, store
from quad_bsmc.sweep.cluster import DASK, LocalCluster, wait_for

GRID = ['--scenario', 'circle,noise_bsmc', '--law', 'bsmc,absmc', '--mass', '1.5,12',
        '--duration', '1', '--quiet', '--no-figures']
TIMEOUT = 60.0   # [s] for a sweep to get going or a killed worker to be gone

pytestmark = pytest.mark.skipif(not os.path.exists(DASK), reason='dask is not installed')


def _rows(path):
    return {grid.row_key(r): r for r in store.load(str(path))}


def test_distributed_rows_equal_the_local_ones_bit_for_bit(cluster, tmp_path, capsys):
    """The same grid on the two workers and on this machine's processes: the same cells, each
    row identical (every metric to the last bit), each cell once."""
    assert app.main(GRID + ['--out', str(tmp_path / 'd'), '--scheduler', cluster.address,
                            '--chunk', '2']) == 0
    assert 'on 2 Dask workers (2 threads)' in capsys.readouterr().err
    assert app.main(GRID + ['--out', str(tmp_path / 'l'), '--workers', '2']) == 0
    d, lo = _rows(tmp_path / 'd' / store.RESULTS), _rows(tmp_path / 'l' / store.RESULTS)
    assert len(d) == 2 * 2 * 2 and d == lo
    assert len(store.load(str(tmp_path / 'd' / store.RESULTS))) == len(d)


def _no_walls(x):
    if isinstance(x, dict):
        return {k: _no_walls(v) for k, v in x.items() if k not in ('wall_time_s', 'out',
                                                                    'history', 'plot',
                                                                    'checkpoint')}
    if isinstance(x, list):
        return [_no_walls(v) for v in x]
    return x


def test_quad_tune_on_the_cluster_gives_the_local_result(cluster, tmp_path, capsys):
    """quad_tune --scheduler: each GA run alone on a worker; the YAML is the local one's
    byte for byte and the history the same but for the wall times; an unreachable scheduler
    is one line, exit 2."""
    from quad_bsmc.apps import tune
    tiny = ['--population', '6', '--generations', '3', '--runs', '3', '--duration', '0.3',
            '--quiet', '--no-validate', '--scenario', 'circle:1', '--scenario',
            'circle_m12:0.5']
    assert tune.main(tiny + ['--out', str(tmp_path / 'local.yaml')]) == 0
    assert tune.main(tiny + ['--out', str(tmp_path / 'dask.yaml'), '--scheduler',
                             cluster.address]) == 0
    a, b = ((tmp_path / f'{n}.yaml').read_text() for n in ('local', 'dask'))
    assert a == b
    ha, hb = (json.loads((tmp_path / f'{n}.json').read_text()) for n in ('local', 'dask'))
    assert _no_walls(ha) == _no_walls(hb) and len(hb['runs']) == 3
    ck = json.loads((tmp_path / 'dask.ckpt.json').read_text())
    assert [r['run'] for r in ck['runs']] == [0, 1, 2] and ck['active'] == []
    capsys.readouterr()
    assert tune.main(tiny + ['--out', str(tmp_path / 'u.yaml'), '--scheduler',
                             'tcp://127.0.0.1:9']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('quad_tune: error: --scheduler tcp://127.0.0.1:9')


def test_a_worker_killed_in_the_middle_loses_nothing(cluster, tmp_path):
    """SIGKILL to a third worker while the sweep runs: its chunks go to the others, the file
    ends complete, no cell twice, every row the local one's."""
    victim = cluster.worker('victim')
    out = tmp_path / 'k'
    masses = ','.join(f'{0.5 + 0.25 * i:g}' for i in range(48))
    argv = ['--scenario', 'circle', '--mass', masses, '--duration', '2', '--chunk', '1',
            '--quiet', '--no-figures']
    p = subprocess.Popen([sys.executable, '-P', '-m', 'quad_bsmc.apps.sweep'] + argv
                         + ['--out', str(out), '--scheduler', cluster.address],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    res = out / store.RESULTS

    def started():
        return res.exists() and len(store.load(str(res))) >= 3
    wait_for(lambda: started() or p.poll() is not None, 'three cells done')
    assert p.poll() is None, p.communicate()
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=TIMEOUT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    rows = store.load(str(res))
    keys = [grid.row_key(r) for r in rows]
    assert len(keys) == 48 and len(set(keys)) == 48
    assert app.main(argv + ['--out', str(tmp_path / 'l'), '--workers', '2']) == 0
    assert {grid.row_key(r): r for r in rows} == _rows(tmp_path / 'l' / store.RESULTS)


def test_ctrl_c_on_the_client_leaves_a_valid_partial_file_that_a_rerun_completes(cluster,
                                                                                 tmp_path):
    """SIGINT to quad_sweep --scheduler while the cluster flies its cells: exit 130 with one
    line, every line of results.jsonl a whole cell; the same command on the same cluster then
    completes the sweep, no cell twice (the local test's grid: test_sweep.py)."""
    out = tmp_path / 'c'
    n = 400
    argv = [sys.executable, '-P', '-m', 'quad_bsmc.apps.sweep', '--scenario', 'circle',
            '--mass', ','.join(f'{0.5 + 0.2 * i:g}' for i in range(n)), '--duration', '5',
            '--chunk', '1', '--quiet', '--no-figures', '--out', str(out), '--scheduler',
            cluster.address]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    res = out / store.RESULTS
    wait_for(lambda: (res.exists() and len(store.load(str(res))) >= 3) or p.poll() is not None,
             'three cells done')
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 130, err
    assert 'interrupted' in err.strip().splitlines()[-1]
    with open(res, encoding='utf-8') as f:
        rows = [json.loads(x) for x in f.read().splitlines()]   # whole lines, each a cell
    assert 3 <= len(rows) < n
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    keys = [grid.row_key(r) for r in store.load(str(res))]
    assert len(keys) == n and len(set(keys)) == n


def test_a_worker_of_another_install_is_refused(tmp_path, capsys):
    """A worker whose quad_bsmc differs by one comment (same version number): the client
    names it, says both fingerprints, exits 2 and flies nothing."""
    import quad_bsmc
    import quad_sim
    other = tmp_path / 'other'
    for pkg in (quad_bsmc, quad_sim):
        shutil.copytree(os.path.dirname(pkg.__file__), other / pkg.__name__,
                        ignore=shutil.ignore_patterns('__pycache__'))
    with open(other / 'quad_bsmc' / 'sweep' / 'fly.py', 'a', encoding='utf-8') as f:
        f.write('# another install\n')
    c = LocalCluster(str(tmp_path))
    try:
        c.worker('odd', env=dict(os.environ, PYTHONPATH=str(other)))
        rc = app.main(GRID + ['--out', str(tmp_path / 'v'), '--scheduler', c.address])
    finally:
        c.stop()
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith('quad_sweep: worker tcp://127.0.0.1:') and 'runs quad_bsmc' in err[0]
    assert fly.fingerprint() in err[0] and 'install the same quad_bsmc' in err[0]
    assert not (tmp_path / 'v' / store.RESULTS).exists()


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    """Nothing listens at the address: one line, exit 2, within the connect timeout."""
    p = subprocess.run([sys.executable, '-P', '-m', 'quad_bsmc.apps.sweep'] + GRID
                       + ['--out', str(tmp_path / 'u'), '--scheduler', 'tcp://127.0.0.1:9'],
                       capture_output=True, text=True, timeout=60)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1, p.stderr
    assert err[0].startswith('quad_sweep: --scheduler tcp://127.0.0.1:9: cannot reach')
