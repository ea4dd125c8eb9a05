"""
Tests of the quad_tune CLI (quad_bsmc.apps.tune) on tiny problems (a few individuals and
generations of sub-second runs): outputs load and validate, bad input exits 2, resume equals
an uninterrupted run, the gene order is docs/MODEL.md 2.7.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from quad_bsmc import batch
from quad_bsmc.apps import tune
from quad_bsmc.controllers import (BSMC_VECTOR_ORDER, Controller, CONTROLLER_NODE,
                                   CONTROLLER_SPECS, default_params, GAIN_NAMES)
from quad_bsmc.laws import LAWS
from quad_sim.config import load_param_file, validate
from quad_sim.scenarios import load_scenarios

TINY = ['--population', '6', '--generations', '3', '--runs', '2', '--duration', '0.3',
        '--quiet', '--no-validate']


def run_cli(tmp_path, *extra, name='t.yaml'):
    """Run quad_tune in-process on a tiny problem; return (exit code, out path)."""
    out = str(tmp_path / name)
    return tune.main(TINY + ['--out', out] + list(extra)), out


@pytest.mark.parametrize('law', ['bsmc', 'smc', 'bsc'])
def test_yaml_loads_validates_and_is_accepted_by_the_controller(tmp_path, law):
    """The YAML has law + exactly the law's 12/24 gains; validate() and Controller take it."""
    rc, out = run_cli(tmp_path, '--law', law)
    assert rc == 0
    flat = load_param_file(out, (CONTROLLER_NODE,))
    typed = validate(CONTROLLER_SPECS, flat, out, require_all=False)
    expect = {f'{law}.{ch}.{n}' for ch in tune.CHANNELS for n in GAIN_NAMES[law]}
    assert set(typed) == expect | {'law'}
    assert typed['law'] == law
    assert all(0.0 <= typed[k] <= 100.0 for k in expect)
    params = default_params()
    params.update(typed)
    Controller(params, 0.001)          # consistent: c1 + lam > 0 etc.
    hist = json.load(open(out[:-5] + '.json'))
    assert len(hist['runs']) == 2 and hist['gene_order'] == tune.gene_names(law)
    assert hist['best_j'] == min(r['j'] for r in hist['runs'])
    assert hist['best_j'] <= hist['default_j']      # the defaults are in the first population
    with open(out[:-5] + '.png', 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_yaml_gains_reproduce_the_reported_objective(tmp_path):
    """The gains read back from the YAML give the J the history reports (bit for bit)."""
    rc, out = run_cli(tmp_path, '--no-init-defaults')
    assert rc == 0
    flat = load_param_file(out, (CONTROLLER_NODE,))
    x = np.array([flat[f'bsmc.{n.split("_")[1]}.{n.split("_")[0]}']
                  for n in tune.gene_names('bsmc')])
    prob = tune.TuneProblem('bsmc', [('circle', 1.0)], 0.3)
    hist = json.load(open(out[:-5] + '.json'))
    assert prob.objective(x[None])[0] == hist['best_j']


@pytest.mark.parametrize('argv, needle', [
    (['--scenario', 'no_such_scenario'], 'no_such_scenario'),
    (['--scenario', 'circle:-1'], 'weight'),
    (['--scenario', 'circle:abc'], 'weight'),
    (['--population', '1'], '--population'),
    (['--elite', '6'], '--elite'),
    (['--duration', '0'], '--duration'),
    (['--resume', '/nonexistent/ckpt.json'], 'not found'),
    (['--scenario', 'noise_bsmc'], 'noise'),
    (['--scenario', 'cirle'], "unknown scenario 'cirle' (did you mean 'circle'? known: "),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, needle):
    """Every bad input prints one 'quad_tune: error:' line naming the problem; exit 2."""
    if 'noise_bsmc' in argv and 'noise_bsmc' not in load_scenarios()[0]:
        pytest.skip('no odometry-noise scenario in config/scenarios.yaml')
    rc = tune.main(TINY + ['--out', str(tmp_path / 'x.yaml')] + argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith('quad_tune: error:') and needle in err[0]


def test_bad_scenario_exit_code_2_from_the_command_line(tmp_path):
    """The real process exits 2 on an unknown --scenario (argparse errors are 2 as well)."""
    cmd = [sys.executable, '-m', 'quad_bsmc.apps.tune', '--scenario', 'nope', '--quiet',
           '--out', str(tmp_path / 'x.yaml')]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert 'nope' in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = subprocess.run(cmd[:3] + ['--law', 'pid'], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    p = subprocess.run(cmd[:3] + ['--law', 'bsmcc'], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    known = ', '.join(sorted(LAWS))   # every registered law
    assert p.stderr == ("quad_tune: argument --law: unknown law 'bsmcc' (did you mean 'bsmc'? "
                        f"known: {known}) (see --help)\n")


def test_unknown_validation_scenario_did_you_mean(tmp_path, capsys):
    """--validate with a typo: exit 2 before any run, one line with the closest name."""
    rc = tune.main(['--validate', 'setpont', '--quiet', '--out', str(tmp_path / 'x.yaml')])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("quad_tune: error: --validate: unknown scenario 'setpont' (did "
                             "you mean 'setpoint'? known: ")


def test_yaml_and_summary_say_whether_the_defaults_were_beaten(tmp_path, capsys):
    """Two individuals, one generation (seed 0): the random one is worse, so the best is
    the defaults; the history says so, and the YAML's header and the summary say it in one
    line. Twenty individuals over ten generations (seed 0) beat them and say that."""
    out = str(tmp_path / 'not.yaml')
    rc = tune.main(['--population', '2', '--generations', '1', '--runs', '1', '--elite', '1',
                    '--duration', '0.3', '--quiet', '--no-validate', '--seed', '0',
                    '--out', out])
    assert rc == 0
    hist = json.load(open(out[:-5] + '.json'))
    assert hist['best_j'] == hist['default_j'] and hist['defaults_beaten'] is False
    line = (f'The defaults were NOT beaten: best J {hist["best_j"]:.6g} >= default J '
            f'{hist["default_j"]:.6g}; these gains are no better than config/controller.yaml.')
    header = open(out).read().splitlines()
    assert header[0].startswith('# GA-tuned BSMC gains') and header[2] == f'# {line}'
    assert line in capsys.readouterr().out.splitlines()
    out = str(tmp_path / 'yes.yaml')
    rc = tune.main(['--population', '20', '--generations', '10', '--runs', '1', '--duration',
                    '0.3', '--quiet', '--no-validate', '--seed', '0', '--out', out])
    hist = json.load(open(out[:-5] + '.json'))
    assert rc == 0 and hist['best_j'] < hist['default_j'] and hist['defaults_beaten'] is True
    assert open(out).read().splitlines()[2] == (
        f'# The defaults were beaten: best J {hist["best_j"]:.6g} < default J '
        f'{hist["default_j"]:.6g}.')


def test_resume_after_an_interruption_equals_an_uninterrupted_run(tmp_path):
    """Stop mid-run, resume from the checkpoint: the same YAML and history as in one go."""
    extra = ['--no-init-defaults', '--together', '1']
    rc, whole = run_cli(tmp_path, *extra, name='whole.yaml')
    assert rc == 0
    args = tune.build_parser().parse_args(TINY + extra + ['--out', str(tmp_path / 'p.yaml')])
    st = tune.settings_from_args(args)
    tuner = tune.Tuner(st, tune.TuneProblem(st['law'], st['scenarios'], st['duration']),
                       together=1)

    class Stop(Exception):
        pass

    def stop_in_second_run(t, stepped):
        if len(t.runs) == 1 and stepped[0].generation == 1:
            raise Stop

    with pytest.raises(Stop):
        tuner.run(stop_in_second_run)
    assert tune.main(['--resume', st['checkpoint'], '--quiet']) == 0
    text = [open(p).read() for p in (whole, st['out'])]
    assert text[0] == text[1]
    a, b = (json.load(open(p[:-5] + '.json')) for p in (whole, st['out']))
    for key in ('best_j', 'best_genes', 'runs_mean_j'):
        assert a[key] == b[key]
    assert [r['best_history'] for r in a['runs']] == [r['best_history'] for r in b['runs']]


def test_runs_together_or_one_by_one_give_the_same_result(tmp_path):
    """--together changes the batching, not the result."""
    outs = []
    for n in ('1', '2'):
        rc, out = run_cli(tmp_path, '--no-init-defaults', '--together', n, name=f'{n}.yaml')
        assert rc == 0
        outs.append(open(out).read())
    assert outs[0] == outs[1]


def test_gene_order_is_model_md_2_7_and_maps_to_the_gain_array():
    """bsmc genes are BSMC_VECTOR_ORDER; smc/bsc take the columns of their gains."""
    assert tune.gene_names('bsmc') == list(BSMC_VECTOR_ORDER)
    x = np.arange(1.0, 13.0)
    g = tune.genes_to_gains('smc', x)[0]
    assert np.array_equal(g[:, 1], x[0::2]) and np.array_equal(g[:, 2], x[1::2])
    assert np.all(g[:, [0, 3]] == 0.0)
    g = tune.genes_to_gains('bsc', x)[0]
    assert np.array_equal(g[:, 0], x[0::2]) and np.array_equal(g[:, 1], x[1::2])


def test_weighted_objective_and_rejected_gain_vectors():
    """J = sum w_s J_s; a vector with c1 + lam = 0 (controller would refuse) gets the penalty."""
    items = [('circle', 1.0), ('figure8', 0.5)]
    prob = tune.TuneProblem('bsmc', items, 0.3)
    x = np.array([prob.default_genes, prob.default_genes])
    x[1, 0:2] = 0.0                                  # c1_x = lam_x = 0
    j = prob.objective(x)
    parts = [tune.TuneProblem('bsmc', [(n, 1.0)], 0.3).objective(x[:1])[0] for n, _ in items]
    assert j[0] == pytest.approx(parts[0] * 1.0 + parts[1] * 0.5, rel=1e-12)
    assert j[1] == batch.DIVERGED_J * 1.5


def test_unknown_mass_tunes_a_controller_that_is_not_told():
    """--unknown-mass: the tuning runs fly with ctrl_mass false (model mass nominal_mass, the
    case of law absmc), so the objective differs from the told one; it is in the settings
    (and so in the checkpoint)."""
    from quad_bsmc import control_core as cc
    from quad_bsmc.laws import ESTIMATORS
    told = tune.TuneProblem('absmc', [('circle_m6', 1.0)], 0.3)
    blind = tune.TuneProblem('absmc', [('circle_m6', 1.0)], 0.3, ctrl_mass=False)
    assert told.setups[0].c[cc.C_MHAT] == 6.0 and blind.setups[0].c[cc.C_MHAT] == 1.5
    assert blind.setups[0].c[cc.C_EST] == ESTIMATORS['absmc'].id
    x = told.default_genes[None]
    assert told.objective(x)[0] != blind.objective(x)[0]
    st = tune.settings_from_args(tune.build_parser().parse_args(
        ['--law', 'absmc', '--unknown-mass', '--out', 'x.yaml']))
    assert st['ctrl_mass'] is False
