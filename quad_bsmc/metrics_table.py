"""
The one way metrics are printed: the fields shown, their number format and the table (text
or Markdown). quad_bringup and quad_analyze print one or two runs with table(); quad_analyze's
report and the suite's README and summary use it too. JSON is quad_sim.cli.json_text (strict:
a non-finite value, e.g. the chattering index of a run shorter than its window, is null).

A field reads one value of a metrics dict (quad_bsmc.metrics) and shows it. With one or two
runs the table has a row per field with its SI unit and a column per run (two runs A, B: also
B - A, headed with their labels, and the relative change, given only where A is not near
zero: see near_zero()); with more runs, a row per run and a column per field.
"""

import math
import re
from typing import Callable, NamedTuple

from quad_bsmc.metrics import BOUND_T0, CHATTER_T0, METRICS

STEP_KEYS = ('rise_time', 'settling_time', 'overshoot')
# [its unit] the largest |A| that is near zero, where a relative change says nothing: an error
# of 1 mm or 1 mrad held for 1 s in IAE and ITAE, its square in ISE, 0.1 % of a fraction,
# 1e-3 of a rate [1/s] or a speed [rad/s]; a time [s] is near zero within one step dt (its
# resolution), see near_zero()
NEAR_ZERO = {'m s': 1e-3, 'rad s': 1e-3, 'm s^2': 1e-3, 'rad s^2': 1e-3, 'm^2 s': 1e-6,
             'rad^2 s': 1e-6, '-': 1e-3, '1/s': 1e-3, 'rad/s': 1e-3}
NEAR_ZERO_NOTE = ('A~0: |A| is near zero, no relative change (below 1e-3 of its unit: 1 mm or '
                  '1 mrad for 1 s in IAE/ITAE, 0.1 % of a fraction; 1e-6 for ISE; one step dt '
                  'for a time)')
_UNIT_OF_PARTS = re.compile(r'\s*([^,(\[]+?)\s*\(([^)]*)\)')   # 'm s (x, y, z), rad s (...)'
_PARTS_IN_UNIT = re.compile(r'[\s,]*([^\[]+?)\s*\[([^\]]*)\]')  # 'rise_time, settling_time [s]'


def fmt(v, nd=4):
    """Format a value: '-' for None, yes/no for a bool, 'nan', nd decimals, or 3 significant
    digits for a tiny or a huge number."""
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if not isinstance(v, (int, float)):
        return str(v)
    if not math.isfinite(v):
        return 'nan'
    if v != 0.0 and (abs(v) < 10 ** -(nd - 1) or abs(v) >= 1e5):
        return f'{v:.3g}'
    return f'{v:.{nd}f}'


def pct(v):
    """Format a fraction as a percentage ('-' for None)."""
    return '-' if v is None else f'{100.0 * v:.2f} %'


def unit_of(key):
    """
    Return the SI unit of a dotted metrics key, read from its quad_bsmc.metrics.METRICS entry
    ('m s' for iae.x, 'rad s' for iae.phi, 'm s + rad s' for iae.total, the plain sum; 's' for
    step.z.rise_time); '' for a key that is no metric.
    """
    head, _, rest = key.partition('.')
    metric = next((x for x in METRICS if x.key == head), None)
    if metric is None:
        return ''
    units = {}
    for unit, names in _UNIT_OF_PARTS.findall(metric.unit):
        units.update((n.strip(), unit) for n in names.split(','))
    for names, unit in _PARTS_IN_UNIT.findall(metric.unit):
        units.update((n.strip(), unit) for n in names.split(',') if n.strip())
    if not units or not rest:
        return metric.unit
    part = rest.rsplit('.', 1)[-1]
    return units.get(part) or ' + '.join(dict.fromkeys(units.values()))


def near_zero(key, value, dt):
    """Return True if |value| of a metric is near zero (NEAR_ZERO of its unit, the larger
    one of a sum's; dt [s] for a time, or 1e-3 s when dt is not known)."""
    floors = [(dt if isinstance(dt, (int, float)) and dt > 0 else 1e-3) if u == 's'
              else NEAR_ZERO.get(u, 1e-3) for u in unit_of(key).split(' + ')]
    return abs(value) < max(floors)


def _get(m, key):
    """Return m's value at a dotted key ('iae.total'), or None if it has none."""
    for part in key.split('.'):
        if not isinstance(m, dict) or part not in m:
            return None
        m = m[part]
    return m


def diverged_text(m):
    """Return 'no', or 'DIVERGED' and when, of a metrics dict."""
    if not m.get('diverged'):
        return 'no'
    at = m.get('diverged_at')
    return 'DIVERGED' + (f' at t = {at:.3f} s' if isinstance(at, (int, float)) else '')


def failsafe_text(m):
    """
    Return one line on the real-time failsafe of a run (its metrics dict's 'failsafe_events'
    and 'stale_commands', quad_bsmc.analysis.failsafe_of): 'failsafe never' or every change
    of phase, and the answers the plant did not apply.
    """
    evs, stale = m.get('failsafe_events'), m.get('stale_commands')
    stale_text = f'stale commands {"not recorded" if stale is None else stale}'
    if evs is None:
        return f'failsafe not recorded (no run_info.yaml); {stale_text}'
    if not evs:
        return f'failsafe never; {stale_text}'
    took = sum(1 for i, e in enumerate(evs) if e['phase'] != 'nominal'
               and (i == 0 or evs[i - 1]['phase'] == 'nominal'))
    what = {'hold': 'hover hold', 'descent': 'descent', 'nominal': 'commands back'}
    seq = ', '.join(f'{what.get(e["phase"], e["phase"])} at t = {e["t"]:.3f} s' for e in evs)
    end = ('' if evs[-1]['phase'] == 'nominal'
           else f'; still in {evs[-1]["phase"]} when the run ended')
    return (f'FAILSAFE took over {took} time{"s" if took != 1 else ""}: {seq}{end}; '
            f'{stale_text}')


class Field(NamedTuple):
    """
    One shown metric.

    :param header: row or column name
    :param key: dotted key of the value in the metrics dict (also the key of difference())
    :param show: value -> text (the key 'diverged' shows 'no' or when the run diverged)
    :param error: an error metric, not meaningful (shown as 'diverged') for a diverged run
    """

    header: str
    key: str
    show: Callable = fmt
    error: bool = False

    def value(self, m):
        """Return the field's value in the metrics dict m (None if absent)."""
        return _get(m, self.key)

    def text(self, m):
        """Return the field's text for the metrics dict m."""
        if self.error and m.get('diverged'):
            return 'diverged'
        if self.key in (m.get('not_available') or {}):
            return 'n/a'
        return self.show(self.value(m))


def detail_fields(ms):
    """Return the fields of the per-run detail: every quad_bsmc.metrics.METRICS entry marked
    shown (a dict one per part: IAE, ISE, ITAE per axis and total; chattering index,
    saturation fraction, max rotor speed, duration), then the step metrics of the axes that
    have them (in any of the metrics dicts ms)."""
    out = []
    for x in METRICS:
        if not x.shown:
            continue
        show = digits(x.decimals)
        out += ([Field(f'{x.key}.{p}', f'{x.key}.{p}', show, x.error) for p in x.parts]
                or [Field(x.key, x.key, show, x.error)])
    axes = []
    for m in ms:
        axes += [a for a in (m.get('step') or {}) if a not in axes]
    for a in axes:
        out += [Field(f'step.{a}.{k}', f'step.{a}.{k}', pct if k == 'overshoot' else fmt)
                for k in STEP_KEYS]
    return out


def per_input(v, spec='.2f'):
    """Format a {u1..u4} dict as 'a / b / c / d' (format spec of each number)."""
    return '-' if not v else ' / '.join(format(v[k], spec) for k in ('u1', 'u2', 'u3', 'u4'))


def _g(v):
    return '-' if v is None else f'{v:g}'


def digits(nd):
    """Return a show function: fmt with nd decimals."""
    return lambda v: fmt(v, nd)


DIVERGED = Field('diverged', 'diverged')
# the one-line-per-run summary of the suite (its stdout and its report's table of every run)
SUMMARY = (
    Field('law', 'law', str), Field('mass [kg]', 'mass', _g), Field('wind', 'wind_scale', _g),
    Field('IAE total', 'iae.total'), Field('ISE total', 'ise.total'),
    Field('ITAE total', 'itae.total'), Field('CI [1/s]', 'chattering_index', digits(3)),
    Field('HFR U1/U2/U3/U4', 'hfr', per_input),
    Field('rotor TV [1/s]', 'rotor_tv', digits(3)),
    Field('saturated', 'saturation_fraction', pct),
    Field('max omega [rad/s]', 'max_rotor_speed', digits(0)),
    Field(f'max err t>={BOUND_T0:g} s [m]', 'max_pos_error_after_t0', digits(3)),
    DIVERGED,
)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def difference(ma, mb, fields=None):
    """Return {key: B - A} of the numeric fields (None where either is missing)."""
    out = {}
    for f in fields or detail_fields([ma]):
        va, vb = f.value(ma), f.value(mb)
        out[f.key] = (vb - va) if _is_number(va) and _is_number(vb) else None
    return out


def grid(headers, rows, markdown=False, left=1):
    """Return rows of cells as a Markdown table, or as aligned text (the first left columns
    left-aligned, the others right-aligned)."""
    rows = [[str(c) for c in r] for r in rows]
    if markdown:
        out = ['| ' + ' | '.join(headers) + ' |', '|' + '---|' * len(headers)]
        out += ['| ' + ' | '.join(r) + ' |' for r in rows]
        return '\n'.join(out) + '\n'
    width = [max(len(str(h)), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    lines = []
    for r in [list(headers)] + rows:
        lines.append('  '.join(c.ljust(width[i]) if i < left else c.rjust(width[i])
                               for i, c in enumerate(r)).rstrip())
    return '\n'.join(lines) + '\n'


def table(runs, fields=None, markdown=False, by_run=None):
    """
    Return the table of the metrics of some runs.

    :param runs: list of (label, metrics dict); a label may be '' for a single run
    :param fields: the Fields to show (default: detail_fields() and the divergence)
    :param by_run: a row per run (default: when there are more than two runs)
    """
    ms = [m for _, m in runs]
    fields = list(fields or detail_fields(ms) + [DIVERGED])
    by_run = len(runs) > 2 if by_run is None else by_run
    if by_run:
        rows = [[label] + [_text(f, m) for f in fields] for label, m in runs]
        return (grid(['run'] + [f.header for f in fields], rows, markdown)
                + _notes(ms, markdown, fields))
    labels = [label or 'value' for label, _ in runs]
    two = len(runs) == 2
    rows = []
    for f in fields:
        row = [f.header, unit_of(f.key).replace(' + ', '+').replace(' ', '·') or '-']
        row += [_text(f, m) for m in ms]
        if two:
            row += _change(f, *ms)
        rows.append(row)
    headers = ['metric', 'unit'] + labels + ([f'{labels[1]} - {labels[0]}', 'change']
                                             if two else [])
    near = two and any(r[-1] == 'A~0' for r in rows)
    return (grid(headers, rows, markdown, left=2)
            + _notes(ms, markdown, fields, [NEAR_ZERO_NOTE] if near else []))


def _text(f, m):
    return diverged_text(m) if f.key == 'diverged' else f.text(m)


def _change(f, ma, mb):
    va, vb = f.value(ma), f.value(mb)
    hidden = f.error and (ma.get('diverged') or mb.get('diverged'))
    if hidden or not (_is_number(va) and _is_number(vb)) or f.key == 'diverged':
        return ['-', '']
    d = vb - va
    if not (math.isfinite(va) and math.isfinite(d)):
        rel = ''
    elif near_zero(f.key, va, ma.get('dt')):
        rel = 'A~0' if d else ''
    else:
        rel = f'{100.0 * d / abs(va):+.1f} %'
    return [f.show(d), rel]


def _step_reasons(ms, fields):
    """Return why the step metrics of fields shown as '-' have no value
    (quad_bsmc.metrics.step_metrics gives None in exactly these cases)."""
    kinds = set()
    for f in fields:
        parts = f.key.split('.')
        if parts[0] != 'step' or len(parts) != 3:
            continue
        for m in ms:
            st = (m.get('step') or {}).get(parts[1])
            if isinstance(st, dict) and st.get(parts[2]) is None:
                kinds.add('none' if st.get('overshoot') is None else parts[2])
    text = {'none': 'step -: no step (the start and the final reference are equal)',
            'rise_time': 'rise_time -: the response never reached 90 % of its step in the run',
            'settling_time': 'settling_time -: still outside the +-2 % band at the end of the '
                             'run'}
    return [text[k] for k in ('none', 'rise_time', 'settling_time') if k in kinds]


def _not_available(ms, fields):
    """Return why the fields shown as 'n/a' are not available (the metrics dicts'
    'not_available', quad_bsmc.metrics.evaluate), one line per reason."""
    keys = {f.key for f in fields}
    by_why = {}
    for m in ms:
        for key, why in (m.get('not_available') or {}).items():
            if key in keys and key not in by_why.setdefault(why, []):
                by_why[why].append(key)
    return [f'n/a ({", ".join(k)}): {why}' for why, k in by_why.items()]


def _notes(ms, markdown, fields=(), more=()):
    """Return the footnotes: the step of the chattering index, the reason of every value
    of fields shown as nan or '-', and the lines more."""
    dts = sorted({m['dt'] for m in ms if _is_number(m.get('dt'))})
    out = []
    if dts:
        out.append('chattering index and TV at dt = ' + ', '.join(f'{d * 1e3:g}' for d in dts)
                   + ' ms (they scale with 1/dt, docs/MODEL.md 6)')
    if any(_is_number(m.get('chattering_index')) and not math.isfinite(m['chattering_index'])
           for m in ms):
        out.append(f'nan: fewer than 4 steps in the chattering window t >= {CHATTER_T0:g} s')
    out += _step_reasons(ms, fields) + list(more)
    out += _not_available(ms, fields)
    return ('\n' if markdown and out else '') + ''.join(f'{line}\n' for line in out)
