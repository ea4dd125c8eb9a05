"""
The real-time plant's command watchdog (docs/MODEL.md Appendix A), without ROS or a clock of
its own: the caller passes the wall time [s] of every event, so the timing is tested on an
injected clock (test/sim/test_failsafe.py) and plant_sim only wires it.

Phases: NOMINAL flies the latest fresh command; HOLD, once the latest command is older than
`stale` [s] of wall time, puts the hover speed on every rotor (no torque: holding a
differential command tipped the vehicle over); DESCENT, once it is older than `grace` [s],
puts sqrt(thrust) x the hover speed on every rotor (thrust x m g of lift). Before the first
command the plant holds hover thrust (no transition is reported) and descends after `grace`.
An answer to a state more than `stale` [s] of simulation time old is not applied (a controller
resumed after a stall answers its backlog) and is counted.

plant_sim logs every reported change with event_line(); quad_sim.graph reads the run's changes
back from its log with parse_event() (run_info.yaml `failsafe_events`).
"""

import math
import re

import numpy as np

NOMINAL, HOLD, DESCENT = 0, 1, 2
PHASE_NAMES = {NOMINAL: 'nominal', HOLD: 'hold', DESCENT: 'descent'}
_EVENT = re.compile(r'failsafe (at|over at) t = (-?[0-9.]+) s: (?:no rotor_cmd for .*?, '
                    r'(holding|descending)|rotor_cmd again)')
_STALE = re.compile(r'stale commands ([0-9]+)')


def event_line(t, change, stale, grace, thrust):
    """
    Return the log line of a reported change of phase (plant_sim logs it).

    :param t: simulation time [s] of the step it applies to
    :param change: (from phase, to phase)
    :param stale, grace: the rule's ages [s]; thrust: the descent lift [x m g]
    """
    before, now = change
    if now == HOLD:
        return f'failsafe at t = {t:.3f} s: no rotor_cmd for {stale:g} s, holding hover thrust'
    if now == DESCENT:
        return (f'failsafe at t = {t:.3f} s: no rotor_cmd for {grace:g} s, descending at '
                f'{thrust:g} m g')
    return f'failsafe over at t = {t:.3f} s: rotor_cmd again (after {PHASE_NAMES[before]})'


def parse_event(line):
    """Return (t [s], phase name) of a line with an event_line() in it, else None."""
    m = _EVENT.search(line)
    if m is None:
        return None
    if m.group(1) == 'over at':
        return float(m.group(2)), PHASE_NAMES[NOMINAL]
    return float(m.group(2)), PHASE_NAMES[HOLD if m.group(3) == 'holding' else DESCENT]


def parse_stale(line):
    """Return the count of a line with 'stale commands N' in it (plant_sim's last line), or
    None."""
    m = _STALE.search(line)
    return int(m.group(1)) if m else None


def failsafe_of(plant_lines):
    """
    Return what plant_sim's log says of its failsafe (event_line, parse_stale):
    'failsafe_events', [{'t': [s] simulated, 'phase': 'hold', 'descent' or 'nominal'
    (commands back)}], and 'stale_commands' (int: answers not applied) when the plant said it
    (its last line; not when it was killed).
    """
    out = {'failsafe_events': []}
    for line in plant_lines:
        ev = parse_event(line)
        if ev is not None:
            out['failsafe_events'].append({'t': ev[0], 'phase': ev[1]})
    for line in reversed(plant_lines):
        n = parse_stale(line)
        if n is not None:
            out['stale_commands'] = n
            break
    return out


class Failsafe:
    """Decide each real-time step's rotor speeds from the age of the latest fresh command."""

    def __init__(self, stale, grace, thrust, hover_speed, start_wall):
        """
        :param stale: age [s] after which a command is no longer applied (hold)
        :param grace: age [s] after which the plant descends
        :param thrust: descent lift as a fraction of the weight [-]
        :param hover_speed: rotor speed of hover [rad/s]
        :param start_wall: wall time [s] of step 0 (the age of "no command yet" counts from it)
        """
        self.stale = float(stale)
        self.grace = float(grace)
        self.hover = np.full(4, float(hover_speed))
        self.descent = np.full(4, math.sqrt(float(thrust)) * float(hover_speed))
        self.last_cmd = None
        self.last_wall = float(start_wall)
        self.phase = HOLD          # hover thrust until the first command
        self.stale_count = 0       # answers not applied: their state was too old
        self.events = []           # (t_sim [s], from phase, to phase) of every reported change
        self._flying = False       # a command has been flown (NOMINAL) at least once

    def command(self, w, stamp_ns, now_ns, wall):
        """
        Take a valid rotor command; return True if it is applied from now on.

        :param w: rotor speeds (4,) [rad/s]
        :param stamp_ns: the state it answers [ns of simulation time]
        :param now_ns: the plant's current step [ns of simulation time]
        :param wall: wall time [s] it was taken
        """
        if (now_ns - stamp_ns) * 1e-9 > self.stale:
            self.stale_count += 1
            return False
        self.last_cmd = w
        self.last_wall = float(wall)
        return True

    def decide(self, t_sim, wall):
        """
        Return (rotor speeds (4,) [rad/s], transition) for the step at t_sim [s] decided at
        wall [s]; transition is None or (from phase, to phase), also kept in events. The hover
        hold before the first command, and its end when the first command arrives, are not
        transitions; a descent before it, and its end, are.
        """
        age = float(wall) - self.last_wall
        if self.last_cmd is not None and age <= self.stale:
            w, phase = self.last_cmd, NOMINAL
        elif age <= self.grace:
            w, phase = self.hover, HOLD
        else:
            w, phase = self.descent, DESCENT
        change = None
        if phase != self.phase and (self._flying or DESCENT in (phase, self.phase)):
            change = (self.phase, phase)
            self.events.append((t_sim, self.phase, phase))
        self.phase = phase
        self._flying = self._flying or phase == NOMINAL
        return w, change
