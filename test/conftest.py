"""Test environment: DDS discovery on localhost, a private ROS domain, a log home; and the
bag contract (bag_checks.check_bag) on every bag the tests make."""

import os
import tempfile

import pytest

import domains

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# a domain of our own for the session's in-process nodes (tests that start processes take
# their own from domains.py), so parallel runs do not cross-talk
os.environ['ROS_DOMAIN_ID'] = str(domains.take())
os.environ.setdefault('HOME', tempfile.gettempdir())
os.environ.setdefault('MPLBACKEND', 'Agg')

_SEEN = set()  # bag directories already checked (or exempted by their test's marker)


@pytest.fixture(autouse=True)
def _bag_contract(request):
    """After the test, check every bag under its tmp_path (see test/bag_checks.py), as its
    bag_contract marker says."""
    yield
    tmp_path = getattr(request.node, 'funcargs', {}).get('tmp_path')
    if tmp_path is None:
        return
    from bag_checks import bag_dirs, check_bag
    marker = request.node.get_closest_marker('bag_contract')
    opts = dict(marker.kwargs) if marker is not None else {}
    for bag in bag_dirs(tmp_path):
        _SEEN.add(bag)
        if not opts.get('skip'):
            check_bag(bag, slack=opts.get('slack', 0), counts=opts.get('counts', True),
                      controller_slack=opts.get('controller_slack'))


@pytest.fixture(scope='session', autouse=True)
def _bag_contract_of_fixtures(tmp_path_factory):
    """At the end of the session, check the bags made outside any test's tmp_path (module
    and session fixtures); an error here names the bag."""
    yield
    from bag_checks import bag_dirs, check_bag
    for bag in bag_dirs(tmp_path_factory.getbasetemp()):
        if bag not in _SEEN:
            check_bag(bag)


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """A Dask cluster of real processes on 127.0.0.1 for one test module
    (quad_bsmc.sweep.cluster.LocalCluster): a scheduler and two workers, w1 and w2."""
    from quad_bsmc.sweep.cluster import LocalCluster
    c = LocalCluster(str(tmp_path_factory.mktemp('dask')))
    try:
        c.worker('w1')
        c.worker('w2')
        yield c
    finally:
        c.stop()
