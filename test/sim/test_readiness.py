"""The graph's readiness rule (quad_sim.readiness.graph_matched) on tables, without ROS."""

from quad_sim.readiness import announcement, graph_matched, missing, read_announcement

PLANT, CTRL, GEN, REC = 'plant_sim', 'bsmc_controller', 'trajectory_generator', 'bag_recorder'


def _full():
    """The tables of a quad_bringup graph with every pair matched both ways."""
    return {
        PLANT: {'pub /odom': (REC, CTRL), 'pub /clock': (REC, GEN),
                'pub /disturbance': (REC,), 'pub /rotor_speeds': (REC,),
                'sub /rotor_cmd': (CTRL,)},
        CTRL: {'sub /odom': (PLANT,), 'sub /reference': (GEN,), 'pub /rotor_cmd': (REC, PLANT),
               'pub /attitude_reference': (REC,), 'pub /controller_state': (REC,)},
        GEN: {'pub /reference': (REC, CTRL), 'pub /reference_path': (REC,),
              'sub /clock': (PLANT,)},
        REC: {f'sub /{t}': (p,) for t, p in (
            ('odom', PLANT), ('clock', PLANT), ('disturbance', PLANT), ('rotor_speeds', PLANT),
            ('rotor_cmd', CTRL), ('attitude_reference', CTRL), ('controller_state', CTRL),
            ('reference', GEN), ('reference_path', GEN))} | {'sub /ground_truth': ()},
    }


OK_ALL = {PLANT: True, CTRL: True, GEN: True, REC: True}


def test_a_graph_matched_both_ways_is_ready():
    """Given the four nodes' tables with every publisher and subscription of a topic naming
    each other (and a recorded topic nobody publishes), the verdict is '' (matched)."""
    assert graph_matched(PLANT, _full(), OK_ALL) == ''


def test_a_pair_matched_one_way_only_is_waited_for():
    """Given the controller matched with the recorder on rotor_cmd but the recorder not yet
    with the controller, the graph waits and says which pair."""
    t = _full()
    t[REC]['sub /rotor_cmd'] = ()
    assert graph_matched(PLANT, t, OK_ALL) == f'{CTRL} -> {REC} on /rotor_cmd'


def test_a_named_node_that_has_not_announced_is_waited_for():
    """Given the controller names the generator but the generator's announcement has not
    come, the graph waits for it; a pending endpoint ('?', None) is waited for too."""
    t = _full()
    del t[GEN]
    assert graph_matched(PLANT, t, OK_ALL) == f'{GEN}: no announcement yet'
    t = _full()
    t[CTRL]['pub /attitude_reference'] = None
    assert graph_matched(PLANT, t, OK_ALL) == (f'{CTRL} -> {REC} on /attitude_reference; '
                                               f'{CTRL}: pub /attitude_reference not matched yet')


def test_a_node_short_of_its_own_minimum_is_waited_for():
    """Given the controller not yet at its own minimum (level WARN), the graph waits."""
    assert graph_matched(PLANT, _full(), dict(OK_ALL, **{CTRL: False})) == \
        f'{CTRL}: its own minimum'


def test_the_graph_is_what_the_root_reaches():
    """Given only the plant and a controller of the package, matched both ways, and no
    recorder named by anyone, the graph is those two (a plant run without a recorder); a
    foreign node named as a peer and not announcing is not waited for."""
    t = {PLANT: {'pub /odom': (CTRL, 'echo_tool'), 'sub /rotor_cmd': (CTRL,)},
         CTRL: {'sub /odom': (PLANT,), 'pub /rotor_cmd': (PLANT,)}}
    assert graph_matched(PLANT, t, {PLANT: True, CTRL: True}) == ''
    t[PLANT]['pub /odom'] = (CTRL, REC)
    assert graph_matched(PLANT, t, {PLANT: True, CTRL: True}) == f'{REC}: no announcement yet'


def test_the_announcement_round_trips_and_says_what_it_waits_for():
    """An announcement read back gives the node's name, table (pending as None) and level;
    a node short of its minimum says which endpoint and how many peers it has."""
    table = {'sub /odom': (PLANT,), 'sub /reference': (), 'pub /rotor_cmd': None}
    needs = {'sub /odom': 1, 'sub /reference': 1}
    assert missing(table, needs) == 'sub /reference (0 matched, 1 needed)'
    msg = announcement(CTRL, table, needs)
    assert msg.message == 'waiting for sub /reference (0 matched, 1 needed)'
    assert read_announcement(msg) == (CTRL, table, False)
    table['sub /reference'] = (GEN,)
    assert read_announcement(announcement(CTRL, table, needs)) == (CTRL, table, True)
