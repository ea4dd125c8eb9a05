"""
The one metrics printer (quad_bsmc.metrics_table): what the tables of quad_bringup,
quad_analyze and the suite show, on metrics dicts with known numbers.
"""

import json
import math

import pytest

from quad_bsmc import metrics_table as mt
from quad_sim.cli import json_text

AXES7 = ('x', 'y', 'z', 'phi', 'theta', 'psi', 'total')


def _m(scale=1.0, diverged=False, ci=12.5):
    """A metrics dict as metrics.from_log returns it, numbers scaled by scale."""
    per = {a: scale * (i + 1) * 0.1 for i, a in enumerate(AXES7)}
    m = {'iae': dict(per), 'ise': {a: v / 10 for a, v in per.items()},
         'itae': {a: v * 10 for a, v in per.items()}, 'chattering_index': ci,
         'tv': {f'u{i}': 1.0 for i in range(1, 5)}, 'hfr': {f'u{i}': 0.25 * i for i in
                                                             range(1, 5)},
         'saturation_fraction': 0.0125, 'max_rotor_speed': 2859.25, 'duration_s': 50.0,
         'dt': 0.001, 'diverged': diverged, 'step': {'z': {'rise_time': 1.2, 'settling_time':
                                                           None, 'overshoot': 0.0379}}}
    if diverged:
        m['diverged_at'] = 37.722
    return m


def _rows(text):
    """Return {first word: the other words} of a table's lines (the unit column dropped)."""
    out = {}
    for ln in text.splitlines():
        words = ln.split()
        if words:
            out[words[0]] = words[2:] if len(words) > 1 and words[1] in UNITS else words[1:]
    return out


UNITS = {'unit', 'm·s', 'rad·s', 'm·s+rad·s', 'm^2·s', 'rad^2·s', 'm^2·s+rad^2·s', 'm·s^2',
         'rad·s^2', 'm·s^2+rad·s^2', '1/s', '-', 'rad/s', 's'}


def test_one_run_has_a_row_per_metric_with_its_value():
    """One run: a row per field (IAE/ISE/ITAE per axis, CI, saturation, max rotor speed,
    duration, step metrics of the axes present), the value formatted once, and the dt."""
    text = mt.table([('', _m())])
    rows = _rows(text)
    assert rows['metric'] == ['value']
    assert rows['iae.total'] == ['0.7000'] and rows['itae.x'] == ['1.0000']
    assert rows['ise.x'] == ['0.0100'] and rows['chattering_index'] == ['12.5000']
    assert rows['max_rotor_speed'] == ['2859.2'] and rows['duration_s'] == ['50.000']
    assert rows['step.z.rise_time'] == ['1.2000'] and rows['step.z.settling_time'] == ['-']
    assert rows['step.z.overshoot'] == ['3.79', '%'] and rows['diverged'] == ['no']
    assert 'step.x.rise_time' not in rows
    assert 'at dt = 1 ms' in text and 'nan:' not in text
    assert text.endswith('\nsettling_time -: still outside the +-2 % band at the end of the '
                         'run\n')
    assert 'rise_time -:' not in text and 'step -:' not in text


def test_every_dash_of_a_step_metric_has_its_reason():
    """A '-' in the step rows is explained once per cause: no step at all (every value
    None), never reached 90 %, never settled; a table without step rows has no such note."""
    m = _m()
    m['step'] = {'x': {'rise_time': None, 'settling_time': None, 'overshoot': None},
                 'z': {'rise_time': None, 'settling_time': None, 'overshoot': 0.0}}
    text = mt.table([('', m)])
    assert _rows(text)['step.x.overshoot'] == ['-']
    notes = text.splitlines()[-3:]
    assert notes == ['step -: no step (the start and the final reference are equal)',
                     'rise_time -: the response never reached 90 % of its step in the run',
                     'settling_time -: still outside the +-2 % band at the end of the run']
    assert '-:' not in mt.table([('r', m)] * 3, mt.SUMMARY)


def test_a_diverged_run_hides_its_error_metrics():
    """A diverged run shows 'diverged' instead of its error integrals, CI and saturation,
    keeps max rotor speed and duration, and says when it diverged."""
    rows = _rows(mt.table([('', _m(diverged=True))]))
    for key in ('iae.x', 'ise.total', 'itae.psi', 'chattering_index', 'saturation_fraction'):
        assert rows[key] == ['diverged'], key
    assert rows['max_rotor_speed'] == ['2859.2']
    assert rows['diverged'] == ['DIVERGED', 'at', 't', '=', '37.722', 's']


def test_two_runs_show_b_minus_a_and_the_change():
    """Two runs: columns A, B, B - A and the relative change; difference() has the same
    numbers, keyed as quad_analyze --json's 'difference'."""
    ma, mb = _m(1.0), _m(1.5)
    rows = _rows(mt.table([('A', ma), ('B', mb)]))
    assert rows['metric'] == ['A', 'B', 'B', '-', 'A', 'change']
    named = _rows(mt.table([('before', ma), ('after', mb)]))
    assert named['metric'] == ['before', 'after', 'after', '-', 'before', 'change']
    assert rows['iae.total'] == ['0.7000', '1.0500', '0.3500', '+50.0', '%']
    d = mt.difference(ma, mb)
    assert d['iae.total'] == pytest.approx(0.35) and d['chattering_index'] == 0.0
    assert d['step.z.settling_time'] is None and 'diverged' not in d
    assert {k for k in d if k.startswith('iae.')} == {f'iae.{a}' for a in AXES7}


def test_many_runs_have_a_row_each_and_markdown_is_a_table():
    """More than two runs: a row per run with the suite's summary fields; the Markdown form
    has the same cells between pipes; an undefined CI is 'nan' with a footnote."""
    runs = [(f'r{i}', dict(_m(i + 1.0), law='bsmc', mass=1.5, wind_scale=0.25, rotor_tv=0.5,
                           max_pos_error_after_t0=0.02)) for i in range(3)]
    runs[2][1]['chattering_index'] = float('nan')
    text = mt.table(runs, mt.SUMMARY)
    lines = text.splitlines()
    assert lines[0].split()[:5] == ['run', 'law', 'mass', '[kg]', 'wind']
    assert lines[1].split()[:5] == ['r0', 'bsmc', '1.5', '0.25', '0.7000']
    assert lines[3].split()[4:8] == ['2.1000', '0.2100', '21.0000', 'nan']
    assert 'nan: fewer than 4 steps' in text
    md = mt.table(runs, mt.SUMMARY, markdown=True)
    assert md.splitlines()[1] == '|' + '---|' * (1 + len(mt.SUMMARY))
    assert md.splitlines()[2].startswith('| r0 | bsmc | 1.5 | 0.25 | 0.7000 | 0.0700 |')
    assert '| 0.25 / 0.50 / 0.75 / 1.00 |' in md.splitlines()[2]


def test_every_row_has_the_si_unit_of_its_metric():
    """The unit column reads quad_bsmc.metrics.METRICS: per axis for the integrals (the total
    a sum of both), per part for the step metrics; the text columns are aligned (every cell of
    a column ends, or for the first two begins, at the same place)."""
    assert mt.unit_of('iae.x') == 'm s' and mt.unit_of('iae.psi') == 'rad s'
    assert mt.unit_of('iae.total') == 'm s + rad s'
    assert mt.unit_of('ise.theta') == 'rad^2 s' and mt.unit_of('itae.y') == 'm s^2'
    assert mt.unit_of('step.z.rise_time') == 's' and mt.unit_of('step.z.overshoot') == '-'
    assert mt.unit_of('max_rotor_speed') == 'rad/s' and mt.unit_of('chattering_index') == '1/s'
    assert mt.unit_of('law') == ''
    text = mt.table([('A', _m()), ('B', _m(2.0))])
    units = {ln.split()[0]: ln.split()[1] for ln in text.splitlines()[1:] if '.' in ln[:12]}
    assert units['iae.total'] == 'm·s+rad·s' and units['ise.x'] == 'm^2·s'
    assert units['step.z.settling_time'] == 's'
    lines = [ln for ln in text.splitlines() if ln.split()[0] in units or ln.startswith('met')]
    head = lines[0]
    unit_at = head.index('unit')
    ends = [head.index(' A ') + 2, head.index(' B ') + 2, head.index('B - A') + 5]
    for ln in lines[1:]:
        assert ln[unit_at - 2:unit_at] == '  ' and ln[unit_at] != ' ', ln
        assert all(ln[e - 1] != ' ' and ln[e:e + 1] in (' ', '') for e in ends), ln
    md = mt.table([('bsmc', _m()), ('smc', _m(2.0))], markdown=True)
    assert md.splitlines()[0] == '| metric | unit | bsmc | smc | smc - bsmc | change |'
    assert '| iae.x | m·s | 0.1000 | 0.2000 | 0.1000 | +100.0 % |' in md


def test_no_relative_change_against_a_near_zero_base():
    """The relative change is given only where |A| is above its unit's near-zero floor
    (1e-3 of the unit, 1e-6 for ISE, dt for a time): the reported overshoot 4.795e-09 ->
    1.488e-4 shows B - A and 'A~0' with its footnote, not +3103176.9 %; 0.002 -> 0.003 is
    +50 %; a rise time below one step is near zero, one above it is not."""
    ma, mb = _m(), _m()
    ma['step']['z']['overshoot'], mb['step']['z']['overshoot'] = 4.795e-09, 1.488e-4
    ma['saturation_fraction'], mb['saturation_fraction'] = 0.002, 0.003
    ma['ise']['x'], mb['ise']['x'] = 5e-7, 1e-6
    ma['step']['z']['rise_time'], mb['step']['z']['rise_time'] = 0.0005, 0.5
    text = mt.table([('A', ma), ('B', mb)])
    rows = _rows(text)
    assert rows['step.z.overshoot'] == ['0.00', '%', '0.01', '%', '0.01', '%', 'A~0']
    assert rows['saturation_fraction'][-2:] == ['+50.0', '%']
    assert rows['ise.x'][-1] == 'A~0' and rows['step.z.rise_time'][-1] == 'A~0'
    assert '3103176' not in text and mt.NEAR_ZERO_NOTE in text.splitlines()
    ma['step']['z']['rise_time'] = 0.002   # two steps of dt = 1 ms
    assert _rows(mt.table([('A', ma), ('B', mb)]))['step.z.rise_time'][-2:] == ['+24900.0',
                                                                              '%']
    assert mt.NEAR_ZERO_NOTE not in mt.table([('A', _m()), ('B', _m(2.0))])
    assert mt.near_zero('iae.total', 9e-4, 0.001) and not mt.near_zero('iae.total', 1e-3, 0.001)


def test_failsafe_line_says_every_change_and_the_stale_commands():
    """The failsafe line of quad_bringup's and quad_analyze's output: never, or each change
    of phase with its time and how many times the failsafe took over, whether it was still on
    at the end; 'not recorded' without run_info.yaml."""
    assert mt.failsafe_text({'failsafe_events': [], 'stale_commands': 0}) == \
        'failsafe never; stale commands 0'
    evs = [{'t': 3.452, 'phase': 'hold'}, {'t': 3.902, 'phase': 'descent'},
           {'t': 4.1, 'phase': 'nominal'}, {'t': 13.276, 'phase': 'hold'}]
    assert mt.failsafe_text({'failsafe_events': evs, 'stale_commands': 803}) == (
        'FAILSAFE took over 2 times: hover hold at t = 3.452 s, descent at t = 3.902 s, '
        'commands back at t = 4.100 s, hover hold at t = 13.276 s; still in hold when the run '
        'ended; stale commands 803')
    assert mt.failsafe_text({'failsafe_events': evs[:3], 'stale_commands': 5}).startswith(
        'FAILSAFE took over 1 time: ')
    assert mt.failsafe_text({'failsafe_events': None, 'stale_commands': None}) == \
        'failsafe not recorded (no run_info.yaml); stale commands not recorded'


def test_json_text_is_strict_and_turns_nan_into_null():
    """The one JSON writer: NaN and infinities become null, numpy values plain numbers;
    the text parses with NaN refused."""
    import numpy as np

    def refuse(name):
        raise AssertionError(name)
    m = dict(_m(ci=float('nan')), extra=np.float64(np.inf), arr=np.array([1.0, np.nan]))
    doc = json.loads(json_text(m), parse_constant=refuse)
    assert doc['chattering_index'] is None and doc['extra'] is None
    assert doc['arr'] == [1.0, None] and doc['iae']['total'] == pytest.approx(0.7)
    assert math.isnan(m['chattering_index'])
