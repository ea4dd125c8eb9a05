"""
One clock in every bag: the log time of each recorded message is simulation time [ns].

The plant is the clock (its /clock stamps). A topic of this package that is stamped with
simulation time by contract (header.stamp of odom, ground_truth, rotor_cmd, rotor_speeds,
disturbance, attitude_reference, the reference chunks and path, Clock.clock, the stamp_s
field of controller_state) is logged at its stamp; anything else (/parameter_events, whose
stamp is the publishing node's own clock, wall time for a tool without use_sim_time, or a
stranger's topic) is logged at the recorder's current simulation time: the latest /clock it
has received. A stamp that cannot be simulation time (negative, unreadable, or more than
MAX_LEAD_NS ahead of that clock) is logged at the clock too, counted, and reported.

A stamp is judged against the frontier, the latest simulation time any stamped topic or
/clock has shown, not against /clock alone: a reliable topic may be delivered late (a lost
sample is resent after a heartbeat), and the other topics must not be restamped meanwhile.

Within a topic the log times never decrease. A bag written this way has every log time in
[0, last /clock + MAX_LEAD_NS]; :func:`check_span` is the reader's side of that contract.

No rclpy here: the recorder node feeds stamps in, the bag reader checks spans.
"""

# [ns] how far ahead of the frontier a stamped message may be and still be logged at its
# stamp; also how far after the last /clock a bag's log times may run. Measured in the lockstep graph: a per-step message overtakes its /clock by one
# step (1 ms); the trajectory generator keeps reference chunks half a chunk ahead
# (horizon 100 at 1 ms: 50 ms). A wall-clock stamp is about 1.8e18 ns ahead.
MAX_LEAD_NS = 1_000_000_000


class LogClock:
    """The recorder's simulation clock and the log-time rule for every message it writes."""

    def __init__(self, max_lead_ns=MAX_LEAD_NS):
        """:param max_lead_ns: the allowed lead of a stamp over the latest /clock [ns]."""
        self.max_lead_ns = int(max_lead_ns)
        self.now_ns = 0          # latest /clock [ns] (0 before the first)
        self.frontier_ns = 0     # latest accepted stamp of any stamped topic or /clock [ns]
        self._started = False    # a /clock has been received
        self._last = {}          # topic -> last log time [ns]
        self.restamped = {}      # topic -> [count, latest stamp that was not sim time or None]

    def _monotone(self, topic, t):
        last = self._last.get(topic, 0)
        if t < last:
            t = last
        self._last[topic] = t
        return t

    def _accept(self, topic, stamp_ns):
        if stamp_ns is not None and 0 <= stamp_ns <= self.frontier_ns + self.max_lead_ns:
            if stamp_ns > self.frontier_ns:
                self.frontier_ns = stamp_ns
            return stamp_ns
        entry = self.restamped.setdefault(topic, [0, None])
        entry[0] += 1
        if stamp_ns is not None:
            entry[1] = stamp_ns
        return self.now_ns

    def clock(self, topic, stamp_ns):
        """
        Return the log time of a /clock message and advance the clock to it.

        The first /clock sets the origin (a replayed bag may start anywhere); a later one
        obeys the same lead rule as every stamped topic.

        :param stamp_ns: Clock.clock [ns], or None if it could not be read
        """
        if not self._started and stamp_ns is not None and stamp_ns >= 0:
            self._started = True
            t = stamp_ns
            self.frontier_ns = max(self.frontier_ns, t)
        else:
            t = self._accept(topic, stamp_ns)
        t = self._monotone(topic, t)
        if t > self.now_ns:
            self.now_ns = t
        return t

    def stamped(self, topic, stamp_ns):
        """
        Return the log time of a message whose stamp is simulation time by contract.

        :param stamp_ns: its stamp [ns], or None if it could not be read
        """
        return self._monotone(topic, self._accept(topic, stamp_ns))

    def receipt(self, topic):
        """Return the log time of a message without a simulation-time stamp: the clock now."""
        return self._monotone(topic, self.now_ns)

    def first_restamp(self, topic):
        """Return True right after the first restamp of a topic (to warn once per topic)."""
        entry = self.restamped.get(topic)
        return entry is not None and entry[0] == 1

    def restamp_summary(self):
        """Return one line on the stamps that were not simulation time, or '' if none."""
        parts = []
        for topic, (count, stamp) in sorted(self.restamped.items()):
            seen = '' if stamp is None else f', latest stamp {stamp * 1e-9:.3f} s'
            parts.append(f'{topic} {count}{seen}')
        if not parts:
            return ''
        return ('messages whose stamps are not simulation time were logged at the '
                'simulation time of receipt: ' + '; '.join(parts))


def check_span(spans, clock_topic='/clock', max_lead_ns=MAX_LEAD_NS):
    """
    Return None if every log time lies in the bag's simulated span, else a one-line reason.

    The simulated span of a bag is that of its /clock topic; a bag without one is not
    checked (its log times may be anything its writer chose). Every topic must end no later
    than max_lead_ns after the last /clock.

    :param spans: topic -> (first log time, last log time) [ns], for topics with messages
    """
    clock = spans.get(clock_topic)
    if clock is None:
        return None
    limit = clock[1] + max_lead_ns
    late = [(last, topic) for topic, (_, last) in spans.items() if last > limit]
    if not late:
        return None
    last, topic = max(late)
    return (f'log times run outside the simulated span: {topic} has messages up to '
            f't = {last * 1e-9:.3f} s, the last {clock_topic} is at t = {clock[1] * 1e-9:.3f} s '
            f'(written by a recorder that logged a stamp that was not simulation time)')
