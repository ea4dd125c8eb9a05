"""
Readiness of the graph: step 0 starts the moment every node has matched the nodes it talks
to, not after a fixed wait.

A node cannot see whether two others have matched each other, so each says what it has
matched: on the latched topic `ready` (diagnostic_msgs/DiagnosticStatus, _ready_qos(); not
recorded: it is start-up bookkeeping, published before simulation time begins) a node
announces, for each of its data publishers and subscriptions, the names of the nodes it is
matched with (one KeyValue per endpoint: key 'pub TOPIC' or 'sub TOPIC', value the names,
sorted and comma-separated, or '?' while DDS has discovered more endpoints on the topic than
it has matched, or their nodes are not known yet); level OK once its own minimum (`needs`) is
met, WARN before, the message saying what it waits for. It looks every LOOK_PERIOD and
publishes when the announcement changes, until its flight has begun (its first per-step
message), then stops looking.

plant_sim judges (graph_matched): starting from itself, the graph is every node named as a
matched peer, transitively, of those the package's (GRAPH_NODES) or that announce (a foreign
node that does not announce is not waited for); it is matched when each of them has announced
OK and every publisher and every subscription of one topic among them name each other. With
the plant's own minimum (its rotor_cmd publisher, wait_subscribers odom subscribers) and the
controller's (a publisher of odom and of reference), a quad_bringup graph is matched only with
all four nodes in it and every pair of endpoints matched both ways: the recorder then takes
everything from step 0 on, and nothing is waited for once it is so.

A controller of one's own (quad_bringup --controller-cmd) does not announce: it is waited for
through the plant's own minimum (its rotor_cmd publisher, and one of the wait_subscribers odom
subscribers) and the recorder's (a rotor_cmd publisher), that is, through the endpoints those
two match themselves; its reference subscription gets the latched chunks whenever it
matches.
"""

from quad_sim.cli import GRAPH_NODES, Topic

READY_TOPIC = 'ready'
_READY_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
_READY_QOS = 'READY'   # reliable, transient local (_ready_qos())
_READY_TEXT = 'readiness before the flight (quad_sim/readiness.py); not recorded'
# the topic as the nodes' interface modules list it (quad_sim.cli.node_help, --help)
READY_PUB = Topic(READY_TOPIC, _READY_TYPE, _READY_QOS, 'publishes', _READY_TEXT)
READY_SUB = Topic(READY_TOPIC, _READY_TYPE, _READY_QOS, 'subscribes', _READY_TEXT)
# [s] wall time between looks at a node's matches before its flight: a look costs one graph
# query per endpoint (about 0.1 ms each here); 0.02 s adds at most that to the start
LOOK_PERIOD = 0.02
# topics every rclpy node has, which say nothing about the graph's data flow
INFRA_TOPICS = ('/parameter_events', '/rosout')
PENDING = '?'
OK, WAITING = 0, 1   # diagnostic_msgs/DiagnosticStatus levels OK and WARN


def _ready_qos(reader=False):
    """
    Return the QoS of READY_TOPIC: reliable, transient-local; a writer keeps its latest
    announcement (a late joiner gets that one), the judge keeps all it receives (a keep-last
    reader keeps the last sample of the topic, not of each writer: three announcements
    arriving together left it with one, and the plant waited 10 s for the other two).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if reader else HistoryPolicy.KEEP_LAST,
                      depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _data_topic(topic):
    return topic not in INFRA_TOPICS and topic.rsplit('/', 1)[-1] != READY_TOPIC


def _peers(node, count, infos):
    """Return the sorted names of the other nodes of infos (endpoints DDS discovered on a
    topic), or None while fewer are matched (count) or a name is not known yet."""
    me = (node.get_name(), node.get_namespace())
    others = [i for i in infos if (i.node_name, i.node_namespace) != me]
    names = {i.node_name for i in others}
    if count < len(others) or any(not n or n.startswith('_') for n in names):
        return None
    return tuple(sorted(names))


def matches(node, takers=()):
    """Return {'pub TOPIC' or 'sub TOPIC': peer names or None (pending)} of a node's data
    endpoints (_peers); takers: its ros_common.Taker subscriptions, which are not in
    node.subscriptions."""
    table = {}
    for pub in node.publishers:
        t = pub.topic_name
        if _data_topic(t):
            table[f'pub {t}'] = _peers(node, pub.get_subscription_count(),
                                       node.get_subscriptions_info_by_topic(t))
    for sub in (*node.subscriptions, *takers):
        t = sub.topic_name
        if _data_topic(t):
            table[f'sub {t}'] = _peers(node, sub.get_publisher_count(),
                                       node.get_publishers_info_by_topic(t))
    return table


def missing(table, needs):
    """Return what of needs ({key: peers needed}) the table does not have yet, as text."""
    out = [f'{key} ({n} matched, {need} needed)' for key, need in needs.items()
           for n in [len(table.get(key) or ())] if n < need]
    return ', '.join(out)


def announcement(name, table, needs):
    """Return the DiagnosticStatus announcing a node's matches."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    why = missing(table, needs)
    return DiagnosticStatus(
        level=bytes([WAITING if why else OK]), name=name,
        message=f'waiting for {why}' if why else 'matched',
        values=[KeyValue(key=k, value=PENDING if v is None else ','.join(v))
                for k, v in sorted(table.items())])


def read_announcement(msg):
    """Return (node name, table, ok) of an announcement."""
    table = {kv.key: None if kv.value == PENDING else
             tuple(n for n in kv.value.split(',') if n) for kv in msg.values}
    level = msg.level[0] if isinstance(msg.level, (bytes, bytearray)) else int(msg.level)
    return msg.name, table, level == OK


def graph_matched(root, tables, ok):
    """
    Judge the graph (module docstring): return '' when it is matched, else what it waits for.

    :param root: the judging node's name (its table and ok are in tables and ok)
    :param tables: node name -> its latest table (matches())
    :param ok: node name -> its own minimum met
    """
    graph, todo, waits = set(), [root], []
    while todo:
        n = todo.pop()
        if n in graph:
            continue
        graph.add(n)
        if n not in tables:
            waits.append(f'{n}: no announcement yet')
            continue
        if not ok.get(n):
            waits.append(f'{n}: its own minimum')
        for key, names in tables[n].items():
            if names is None:
                waits.append(f'{n}: {key} not matched yet')
                continue
            todo.extend(m for m in names if m in GRAPH_NODES or m in tables)
    for a in sorted(graph & set(tables)):
        for key, names in tables[a].items():
            kind, topic = key.split(' ', 1)
            if kind != 'pub':
                continue
            for b in sorted(graph & set(tables)):
                subs = tables[b].get(f'sub {topic}', ())
                if f'sub {topic}' in tables[b] and b != a and (
                        b not in (names or ()) or a not in (subs or ())):
                    waits.append(f'{a} -> {b} on {topic}')
    return '; '.join(sorted(set(waits)))


class Announcer:
    """Announce a node's matches on READY_TOPIC until its flight begins."""

    def __init__(self, node, needs, begun, takers=()):
        """
        :param needs: {key: number of peers} the node's own minimum ({'sub /odom': 1})
        :param begun: callable, true once the node took its first per-step message
        :param takers: the node's ros_common.Taker subscriptions (matches())
        """
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.clock import Clock, ClockType
        self.node = node
        self.needs = dict(needs)
        self.begun = begun
        self.takers = tuple(takers)
        self.last = None
        self.pub = node.create_publisher(DiagnosticStatus, READY_TOPIC, _ready_qos())
        # the wall clock: simulation time does not run before the flight
        self.timer = node.create_timer(LOOK_PERIOD, self.look,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.look()

    def look(self):
        """Publish the announcement if it changed; stop looking once the flight began."""
        if self.begun():
            self.timer.cancel()
            return
        msg = announcement(self.node.get_name(), matches(self.node, self.takers),
                           self.needs)
        if msg != self.last:
            self.last = msg
            self.pub.publish(msg)


class Judge:
    """The plant's side: the latest announcement of every node, and the verdict."""

    def __init__(self, node, needs):
        """Subscribe READY_TOPIC; needs is the judging node's own minimum (Announcer)."""
        from diagnostic_msgs.msg import DiagnosticStatus
        self.node = node
        self.needs = dict(needs)
        self.tables, self.ok = {}, {}
        self.sub = node.create_subscription(DiagnosticStatus, READY_TOPIC, self._on_ready,
                                            _ready_qos(reader=True))

    def _on_ready(self, msg):
        name, table, ok = read_announcement(msg)
        if name != self.node.get_name():
            self.tables[name], self.ok[name] = table, ok

    def waiting_for(self):
        """Return '' when the graph is matched, else what it waits for."""
        me = self.node.get_name()
        table = matches(self.node)
        tables = dict(self.tables, **{me: table})
        ok = dict(self.ok, **{me: not missing(table, self.needs)})
        return graph_matched(me, tables, ok)

    def close(self):
        """Stop listening (the flight begins)."""
        self.node.destroy_subscription(self.sub)
