"""The one clock of every bag (quad_sim.log_time): the recorder's log-time rule and the
reader's span check, on injected stamps."""

import pytest

from quad_sim.log_time import check_span, LogClock, MAX_LEAD_NS

MS = 1_000_000
WALL = 1_797_589_177_506_000_000  # [ns] a wall-clock stamp of 2026


def _flown(lc, steps):
    """Feed the lockstep pattern of `steps` steps: odom k, /clock k, rotor_cmd k."""
    out = []
    for k in range(steps):
        out.append(lc.stamped('/odom', k * MS))
        out.append(lc.clock('/clock', k * MS))
        out.append(lc.stamped('/rotor_cmd', k * MS))
    return out


def test_stamped_topics_log_at_their_stamp():
    lc = LogClock()
    out = _flown(lc, 5)
    assert out == [k * MS for k in range(5) for _ in range(3)]
    assert lc.now_ns == 4 * MS
    assert lc.restamped == {} and lc.restamp_summary() == ''


def test_odom_ahead_of_its_clock_and_reference_chunks_ahead_keep_their_stamp():
    lc = LogClock()
    lc.clock('/clock', 10 * MS)
    assert lc.stamped('/odom', 11 * MS) == 11 * MS        # one step ahead of /clock
    assert lc.stamped('/reference', 60 * MS) == 60 * MS   # half a chunk ahead
    assert lc.stamped('/reference', 10 * MS + MAX_LEAD_NS) == 10 * MS + MAX_LEAD_NS


def test_wall_clock_stamp_is_logged_at_the_clock_and_counted():
    lc = LogClock()
    _flown(lc, 3)
    assert lc.stamped('/rotor_cmd', WALL) == 2 * MS
    assert lc.stamped('/rotor_cmd', 2 * MS + MAX_LEAD_NS + 1) == 2 * MS
    assert lc.restamped == {'/rotor_cmd': [2, 2 * MS + MAX_LEAD_NS + 1]}
    assert lc.first_restamp('/odom') is False
    line = lc.restamp_summary()
    assert '/rotor_cmd 2' in line and 'latest stamp 1.002 s' in line


def test_unreadable_and_negative_stamps_go_to_the_clock():
    lc = LogClock()
    lc.clock('/clock', 5 * MS)
    assert lc.stamped('/odom', None) == 5 * MS
    assert lc.stamped('/odom', -1) == 5 * MS
    assert lc.restamped['/odom'] == [2, -1]


def test_parameter_events_are_logged_at_receipt_whatever_their_stamp():
    lc = LogClock()
    assert lc.receipt('/parameter_events') == 0               # before the first /clock
    _flown(lc, 20)
    assert lc.receipt('/parameter_events') == 19 * MS
    assert lc.restamped == {}


def test_log_times_never_go_back_within_a_topic():
    lc = LogClock()
    lc.clock('/clock', 50 * MS)
    assert lc.stamped('/rotor_cmd', WALL) == 50 * MS   # restamped at the clock
    assert lc.stamped('/rotor_cmd', 49 * MS) == 50 * MS  # a late answer cannot go back
    assert lc.stamped('/odom', 49 * MS) == 49 * MS      # other topics are independent


def test_a_late_clock_does_not_restamp_the_other_topics():
    """A /clock delivered 5 s late (a resent sample): odometry and commands go on at their
    stamps, judged against the frontier they advance themselves."""
    lc = LogClock()
    lc.clock('/clock', 0)
    for k in range(1, 5001):
        assert lc.stamped('/odom', k * MS) == k * MS
        assert lc.stamped('/rotor_cmd', k * MS) == k * MS
    assert lc.restamped == {}
    assert lc.receipt('/parameter_events') == 0   # at the plant's clock, which lags
    assert lc.clock('/clock', 1 * MS) == 1 * MS


def test_first_clock_is_the_origin_and_a_later_jump_is_refused():
    lc = LogClock()
    assert lc.clock('/clock', 20_000 * MS) == 20_000 * MS  # a replay starting at 20 s
    assert lc.clock('/clock', WALL) == 20_000 * MS
    assert lc.now_ns == 20_000 * MS
    assert lc.restamped['/clock'][0] == 1


def test_check_span_accepts_the_lead_and_refuses_beyond_it():
    spans = {'/clock': (0, 999 * MS), '/odom': (0, 999 * MS),
             '/reference': (0, 999 * MS + MAX_LEAD_NS)}
    assert check_span(spans) is None
    spans['/parameter_events'] = (100 * MS, WALL)
    why = check_span(spans)
    assert why.startswith('log times run outside the simulated span: /parameter_events')
    assert '1797589177.506 s' in why and 'last /clock is at t = 0.999 s' in why
    assert '\n' not in why


def test_check_span_ignores_bags_without_clock():
    assert check_span({'/odom': (0, WALL)}) is None


@pytest.mark.parametrize('lead', [0, MS])
def test_lead_is_a_parameter(lead):
    lc = LogClock(max_lead_ns=lead)
    assert lc.stamped('/odom', MS) == (MS if lead else 0)
