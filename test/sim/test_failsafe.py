"""The real-time failsafe rule (quad_sim.failsafe) on an injected clock: every timing exact,
so the process test only has to prove that plant_sim wires it."""

import math

import numpy as np
import pytest

from quad_sim.failsafe import DESCENT, Failsafe, HOLD, NOMINAL
from quad_sim.nodes.plant_spec import RUN_DEFAULTS

STALE = RUN_DEFAULTS['failsafe_stale']    # [s]
GRACE = RUN_DEFAULTS['failsafe_grace']    # [s]
THRUST = RUN_DEFAULTS['failsafe_thrust']  # [-]
HOVER = 1111.0                            # [rad/s] any hover speed
DT = 0.001                                # [s] a step
DT_NS = 1_000_000
W = np.array([1000.0, 1010.0, 1020.0, 1030.0])


def _fly(fs, steps, answer, period=DT):
    """
    Step a Failsafe like plant_sim's real-time loop: the command answering step k arrives
    at wall (k + 1/2) period if answer(k), and the step is decided at its deadline, wall
    (k + 1) period (half a period apart: no age lands on a threshold).
    Return (speeds (steps, 4), phases (steps,)).
    """
    out, phases = np.empty((steps, 4)), np.empty(steps, int)
    for k in range(steps):
        if answer(k):
            fs.command(W, k * DT_NS, k * DT_NS, (k + 0.5) * period)
        out[k], _ = fs.decide(k * DT, (k + 1) * period)
        phases[k] = fs.phase
    return out, phases


def _runs(phases):
    """Return [(phase, first step, length)] of the runs of equal phase."""
    edges = np.flatnonzero(np.diff(phases)) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [len(phases)]))
    return [(int(phases[a]), int(a), int(b - a)) for a, b in zip(starts, ends)]


def test_commands_fly_unchanged_while_fresh():
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    w, ph = _fly(fs, 1000, lambda k: True)
    assert np.array_equal(w, np.tile(W, (1000, 1)))
    assert fs.events == [] and fs.stale_count == 0


def test_silence_holds_hover_after_stale_then_descends_after_grace_exactly():
    """Commands stop after step 499: the hold starts at the first decision with age > stale,
    the descent at the first with age > grace, and they come back at the first answer."""
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    silent = range(500, 1500)
    w, ph = _fly(fs, 2000, lambda k: k not in silent)
    last = 499
    # age at the decision of step k = (k - last + 1/2) DT: hold from age > stale, descent
    # from age > grace
    k_h = last + round(STALE / DT)
    k_d = last + round(GRACE / DT)
    assert _runs(ph) == [(NOMINAL, 0, k_h), (HOLD, k_h, k_d - k_h), (DESCENT, k_d, 1500 - k_d),
                         (NOMINAL, 1500, 500)]
    assert np.all(w[k_h:k_d] == HOVER)
    assert np.all(w[k_d:1500] == math.sqrt(THRUST) * HOVER)
    assert [(round(t, 9), a, b) for t, a, b in fs.events] == [
        (round(k_h * DT, 9), NOMINAL, HOLD), (round(k_d * DT, 9), HOLD, DESCENT),
        (1.5, DESCENT, NOMINAL)]
    # the hold lasts grace - stale of wall time, to the step
    assert (k_d - k_h) * DT == pytest.approx(GRACE - STALE, abs=DT)


def test_age_equal_to_stale_is_still_fresh():
    """The edges, with ages exact in binary: age == stale flies, age == grace holds."""
    fs = Failsafe(0.25, 0.5, THRUST, HOVER, 0.0)
    fs.command(W, 0, 0, 1.0)
    assert fs.decide(0.0, 1.25)[0] is W and fs.phase == NOMINAL
    assert fs.decide(0.0, 1.25 + 2 ** -20)[1] == (NOMINAL, HOLD)
    assert fs.decide(0.0, 1.5)[1] is None and fs.phase == HOLD
    assert fs.decide(0.0, 1.5 + 2 ** -20)[1] == (HOLD, DESCENT)


def test_stale_answers_are_counted_and_do_not_refresh_the_age():
    """A controller resumed after a stall answers its backlog: states older than stale
    (simulation time) are not applied and keep the descent going."""
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    fs.command(W, 0, 0, 0.0)
    fs.decide(0.0, 0.0)
    now_ns = 2_000 * DT_NS
    for k in range(0, 1900):                       # backlog: states 0..1.9 s, at 2 s
        assert fs.command(W, k * DT_NS, now_ns, 2.0) is False
    assert fs.stale_count == 1900
    assert fs.decide(2.0, 2.0)[1] == (NOMINAL, DESCENT)   # one decision after a long stall
    assert fs.command(W, now_ns - int(STALE * 1e9), now_ns, 2.0) is True
    assert fs.decide(2.0, 2.0)[1] == (DESCENT, NOMINAL)


def test_before_the_first_command_hover_then_descent_and_no_false_alarm():
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, DT / 2)   # age (k + 1/2) DT at step k
    w, ph = _fly(fs, 800, lambda k: k >= 700)
    k_d = round(GRACE / DT)
    assert _runs(ph) == [(HOLD, 0, k_d), (DESCENT, k_d, 700 - k_d), (NOMINAL, 700, 100)]
    assert [(a, b) for _, a, b in fs.events] == [(HOLD, DESCENT), (DESCENT, NOMINAL)]
    fs2 = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    _fly(fs2, 300, lambda k: k >= 100)               # first command within the grace
    assert fs2.events == []                          # start-up hover is not a failsafe


def test_a_stall_longer_than_grace_is_hold_and_descent_at_once():
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    fs.command(W, 0, 0, 0.0)
    fs.decide(0.0, 0.0)
    assert fs.decide(0.001, GRACE + 0.1)[1] == (NOMINAL, DESCENT)


@pytest.mark.parametrize('factor', [0.5, 2.0])
def test_wall_time_not_sim_time_sets_the_hold(factor):
    """At real-time factor f a step takes DT / f of wall time: the hold lasts grace - stale
    of wall time, (grace - stale) f of simulated time."""
    fs = Failsafe(STALE, GRACE, THRUST, HOVER, 0.0)
    _, ph = _fly(fs, 3000, lambda k: k < 500, period=DT / factor)
    hold = [n for p, _, n in _runs(ph) if p == HOLD][0]
    assert hold * DT == pytest.approx((GRACE - STALE) * factor, abs=DT)


def test_zero_stale_and_grace():
    fs = Failsafe(0.0, 0.0, THRUST, HOVER, 0.0)
    fs.command(W, 0, 0, 1.0)
    assert fs.decide(0.0, 1.0)[0] is W
    assert fs.decide(0.0, 1.0 + 1e-9)[1] == (NOMINAL, DESCENT)


def test_logged_changes_are_read_back_for_run_info():
    """Every change the plant logs (failsafe.event_line, behind rclpy's prefix) is read back
    by quad_sim.failsafe.failsafe_of with its time and phase, and the stale count from the
    plant's last line ('done: ...' or 'stopped at ...'); other lines are ignored."""
    from quad_sim import failsafe as fs
    from quad_sim.failsafe import failsafe_of
    changes = [(3.452, (NOMINAL, HOLD)), (3.902, (HOLD, DESCENT)), (4.1, (DESCENT, NOMINAL)),
               (13.276, (NOMINAL, HOLD)), (13.3, (HOLD, NOMINAL))]
    lines = ['[INFO] [1.0] [plant_sim]: step 0 now: the graph is matched (0.2 s of waiting)']
    lines += [f'[WARN] [1.5] [plant_sim]: {fs.event_line(t, c, STALE, GRACE, THRUST)}'
              for t, c in changes]
    assert 'holding hover thrust' in lines[1] and f'descending at {THRUST:g} m g' in lines[2]
    assert 'failsafe over at t = 4.100 s: rotor_cmd again (after descent)' in lines[3]
    lines.append('[INFO] [2.0] [plant_sim]: done: 30000 steps (30.000 s simulated) in 30.1 s '
                 'wall, real-time factor 1.00; refused commands 0, stale commands 803, max '
                 'lateness 0.0400 s')
    got = failsafe_of(lines)
    assert got == {'stale_commands': 803, 'failsafe_events': [
        {'t': 3.452, 'phase': 'hold'}, {'t': 3.902, 'phase': 'descent'},
        {'t': 4.1, 'phase': 'nominal'}, {'t': 13.276, 'phase': 'hold'},
        {'t': 13.3, 'phase': 'nominal'}]}
    assert failsafe_of(lines[:1] + ['[INFO] [2.0] [plant_sim]: stopped at t = 1.250 s; stale '
                                    'commands 7, max lateness 0.0100 s']) == \
        {'stale_commands': 7, 'failsafe_events': []}
    assert failsafe_of(lines[:3]) == {'failsafe_events': got['failsafe_events'][:2]}
