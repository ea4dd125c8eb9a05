"""quad_sweep on this machine: the grid and its refusals, the rows (the suite's in-process
numbers, quad_analyze's iae object), resume after an interruption, a torn last line, Ctrl-C."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from quad_bsmc.apps import sweep as app
from quad_bsmc.sweep import fly, grid, maps, store
from quad_sim.cli import plain
from quad_sim.scenarios import get_scenario

# 2 laws x 2 masses x 1 wind, 1 s cells
SMALL = ['--scenario', 'circle', '--law', 'bsmc,absmc', '--mass', '1.5,12', '--wind', '0.5',
         '--duration', '1', '--quiet', '--no-figures', '--workers', '2']


def lines(path):
    with open(path, encoding='utf-8') as f:
        return f.read().splitlines()


@pytest.mark.parametrize('argv, needle', [
    (['--mass', '1,abc'], "--mass: 'abc' is not a number"),
    (['--mass', '-2'], '--mass: -2.0 is outside [0.05, 100]'),
    (['--mass', '1,1'], "--mass: '1' is given twice"),
    (['--wind', '0,nan'], "--wind: 'nan' is not a number"),
    (['--law', 'bsmc,bsmcc'], "--law: 'bsmcc' is not one of"),
    (['--scenario', 'circl'], "unknown scenario 'circl' (did you mean 'circle'?"),
    (['--seeds', '3'], "--seeds 3: scenario 'circle' has no odometry noise"),
    (['--seeds', '0'], '--seeds: 0 is not a whole number'),
    (['--params-file', 'nope.yaml'], '--params-file: nope.yaml'),
])
def test_a_bad_grid_is_one_line_exit_2_before_anything_flies(tmp_path, capsys, argv, needle):
    """A malformed grid is refused with one line and exit 2; no output folder is made."""
    out = tmp_path / 'out'
    base = ['--scenario', 'circle', '--out', str(out), '--quiet']
    rc = app.main(base + argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith('quad_sweep: ') and needle in err[0]
    assert not out.exists()


def test_the_grid_is_the_product_of_its_axes_and_seeds_follow_the_scenario():
    """Every scenario x law x mass x wind x seed x params once; seeds of a noisy scenario
    start at its own; the cell's scenario carries them."""
    jobs = grid.build('noise_bsmc,circle', 'bsmc,smc', '1.5,6', '0,1', 1, 2.0)
    assert len(jobs) == 2 * 2 * 2 * 2 and len({jb.cell.key() for jb in jobs}) == len(jobs)
    jobs = grid.build('noise_bsmc', None, None, None, 3, None)
    s0 = get_scenario('noise_bsmc').odom_noise['seed']
    assert [jb.cell.seed for jb in jobs] == [s0, s0 + 1, s0 + 2]
    assert [jb.scenario.odom_noise['seed'] for jb in jobs] == [s0, s0 + 1, s0 + 2]
    assert jobs[0].cell.duration == get_scenario('noise_bsmc').duration


def test_a_row_is_the_suites_in_process_run(tmp_path):
    """A cell's row: its key, then metrics.extended() of the same run flown here (iae the
    object quad_analyze --json prints), to the last bit; two seeds differ."""
    out = tmp_path / 's'
    assert app.main(['--scenario', 'noise_bsmc', '--seeds', '2', '--mass', '6', '--duration',
                     '1', '--out', str(out), '--quiet', '--no-figures', '--workers', '1']) == 0
    rows = {r['seed']: r for r in store.load(str(out / store.RESULTS))}
    assert len(rows) == 2
    veh, plant = fly.vehicle_and_plant()
    for seed, row in rows.items():
        scn = get_scenario('noise_bsmc').with_(mass=6.0, duration=1.0,
                                               odom_noise=dict(get_scenario(
                                                   'noise_bsmc').odom_noise, seed=seed))
        m, e = fly.measure(fly.fly(scn, fly.controller_params(), veh, plant), scn)
        want = dict(scenario='noise_bsmc', law='bsmc', mass=6.0, wind=0.0, seed=seed,
                    params='default', duration=1.0, **m, estimate=e)
        assert row == json.loads(json.dumps(plain(want)))
    assert rows[1]['iae'] != rows[2]['iae']


def test_resume_flies_only_the_missing_cells_and_a_torn_line_is_cut(tmp_path, capsys):
    """Rerun after an interruption that left two cells and half a line: the torn line is cut,
    the two cells stay as they were, the other two are flown, no cell twice; rows equal an
    uninterrupted sweep's; a rerun of a complete sweep flies nothing."""
    full = tmp_path / 'full'
    assert app.main(SMALL + ['--out', str(full)]) == 0
    ref = {grid.row_key(r): r for r in store.load(str(full / store.RESULTS))}
    assert len(ref) == 4
    part = tmp_path / 'part'
    part.mkdir()
    kept = lines(full / store.RESULTS)[:2]
    (part / store.RESULTS).write_text('\n'.join(kept) + '\n' + kept[0][:57], encoding='utf-8')
    capsys.readouterr()
    assert app.main(SMALL + ['--out', str(part)]) == 0
    assert '4 cells, 2 already in' in capsys.readouterr().err
    got = lines(part / store.RESULTS)
    assert got[:2] == kept and len(got) == 4
    rows = [json.loads(x) for x in got]
    assert {grid.row_key(r): r for r in rows} == ref
    assert app.main(SMALL + ['--out', str(part)]) == 0
    assert '0 to fly' in capsys.readouterr().err and lines(part / store.RESULTS) == got


def test_a_line_that_is_no_cell_is_refused(tmp_path, capsys):
    """A results.jsonl with a complete line that is not a cell: one line, exit 2."""
    (tmp_path / store.RESULTS).write_text('{"scenario": "circle"}\n', encoding='utf-8')
    assert app.main(SMALL + ['--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'line 1: not a cell of quad_sweep' in err[0]


def test_summary_says_where_each_variant_stays_bounded(tmp_path):
    """maps: the worst seed decides; the summary counts the bounded cells, the masses
    bounded at every wind and the largest wind bounded at every mass."""
    P = maps.Point
    pts = maps.worst([P('a', 1.0, 0.0, 1.0, False, True), P('a', 1.0, 0.0, 5.0, False, False),
                      P('a', 1.0, 1.0, 2.0, False, True), P('a', 2.0, 0.0, 3.0, False, True),
                      P('a', 2.0, 1.0, 9.0, True, False)])
    by = {(p.mass, p.wind): p for p in pts}
    assert by[(1.0, 0.0)] == P('a', 1.0, 0.0, 5.0, False, False)
    assert maps.bounded_rows(pts, ['a']) == ['| a | 2 of 4 | none | none |']
    fixed = [p._replace(bounded=True) if (p.mass, p.wind) == (1.0, 0.0) else p for p in pts]
    assert maps.bounded_rows(fixed, ['a']) == ['| a | 3 of 4 | 1 | 0 |']
    lines_ = maps.section(fixed, ['a'], 'circle')
    assert '| 2 | 3.00 | – |' in lines_
    assert maps.figure(fixed, ['a'], str(tmp_path / 'm.png')) and (tmp_path / 'm.png').stat(
    ).st_size > 1000


def test_ctrl_c_leaves_a_valid_partial_file_that_a_rerun_completes(tmp_path):
    """SIGINT to a running quad_sweep: exit 130 with one line, every line of results.jsonl a
    whole cell; the same command then completes the sweep, no cell twice."""
    out = tmp_path / 'c'
    # 400 cells of 5 s (about 4 s of work on 2 quiet cores): with 40 cells of 2 s, a run
    # niced beside a full test run had flown them all by the time the starved poll below
    # sent its SIGINT (exit 0)
    n = 400
    argv = [sys.executable, '-P', '-m', 'quad_bsmc.apps.sweep', '--scenario', 'circle',
            '--mass', ','.join(f'{0.5 + 0.2 * i:g}' for i in range(n)), '--duration', '5',
            '--chunk', '1', '--workers', '2', '--quiet', '--no-figures', '--out', str(out)]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    res = out / store.RESULTS
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and p.poll() is None:
        if res.exists() and len(lines(res)) >= 3:
            break
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert 'interrupted' in err.strip().splitlines()[-1]
    rows = [json.loads(x) for x in lines(res)]
    assert 3 <= len(rows) < n
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    keys = [grid.row_key(json.loads(x)) for x in lines(res)]
    assert len(keys) == n and len(set(keys)) == n
    assert os.path.exists(out / app.SUMMARY)


def test_the_suites_map_is_flown_and_drawn_by_the_sweep():
    """The suite beyond's group 'map' goes through the sweep's engine: each run's metrics and
    estimate are those of the suite's own in-process run to the last bit, it keeps no record,
    and the report's map is maps.section of its points."""
    from quad_bsmc.suite import beyond, runner
    from quad_sim.scenarios import load_suite
    items = [it for it in load_suite('beyond') if it.group == beyond.MAP_GROUP]
    pick = [items[0], items[len(items) // 2], items[-1]]
    other = [it for it in load_suite('beyond') if it.group == 'payload'][:1]
    res = runner.run_items(pick + other, duration=1.0, workers=2, keep=(other[0].label,))
    assert [r.label for r in res] == [it.label for it in pick + other]
    for it, r in zip(pick, res):
        scn = it.scenario.with_(duration=1.0)
        m, e = fly.measure(runner.run_in_process(it, duration=1.0), scn)
        assert r.record is None and repr((r.metrics, r.estimate)) == repr((m, e))
    assert res[-1].record is not None
    pts = beyond.map_points(res)
    assert len(pts) == 3
    assert beyond._map(res, {}) == maps.section(pts, beyond.VARIANTS, 'circle')
    assert any(line.startswith('| bsmc told | ') for line in beyond.section(res))


def test_the_console_script_answers_help():
    """quad_sweep is installed beside the interpreter and answers --help with exit 0."""
    exe = os.path.join(os.path.dirname(sys.executable), 'quad_sweep')
    res = subprocess.run([exe, '--help'], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and '--scheduler ADDRESS' in res.stdout and res.stderr == ''
