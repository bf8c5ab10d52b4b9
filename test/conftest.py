"""
Test-wide settings and the fixtures of the tests that run nodes.

Every pytest process holds a ROS 2 domain of its own for its lifetime (from
``ros_support.DOMAINS``: machine-wide, lock files) with localhost-only
discovery, so a stray node never talks to another run; every test that starts
nodes or processes takes a further domain of its own: ``ros`` (a module's
in-process nodes), ``ros_domain`` (one test's processes) or ``domain_pool``
(module-scoped fixtures).
"""
import os

from hypothesis import settings as _hsettings
import pytest
from ros_support import DOMAINS, FailedAttempt

os.environ['ROS_DOMAIN_ID'] = str(DOMAINS.take())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

# Property-based tests: `make test` (and CI) runs a fixed, derandomized set of
# examples, so a run is repeatable and a red CI is a regression, not a new draw;
# `pytest --hypothesis-profile=explore` draws fresh examples to hunt for new
# failures (add what it finds as an @example).
_hsettings.register_profile('repeatable', derandomize=True, print_blob=True)
_hsettings.register_profile('explore', derandomize=False, max_examples=1000)
_hsettings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'repeatable'))


@pytest.fixture(scope='session')
def domain_pool():
    """Return the machine-wide ROS domain allocator (``take()``, ``release(id)``)."""
    return DOMAINS


@pytest.fixture()
def ros_domain():
    """Give the test a ROS domain id of its own, released after it."""
    domain = DOMAINS.take()
    yield domain
    DOMAINS.release(domain)


@pytest.fixture(scope='module')
def ros():
    """Initialise rclpy's default context on a domain of the module's own; yield it."""
    rclpy = pytest.importorskip('rclpy')
    domain = DOMAINS.take()
    rclpy.init(domain_id=domain)
    try:
        yield rclpy.get_default_context()
    finally:
        rclpy.try_shutdown()
        DOMAINS.release(domain)


# -- retried tests: every failed attempt is listed, also when a later one passed --
_FAILED_ATTEMPTS = []


def pytest_warning_recorded(warning_message, when, nodeid, location):
    """Collect the failed attempts of ``ros_support.retried`` tests."""
    if issubclass(warning_message.category, FailedAttempt):
        _FAILED_ATTEMPTS.append((nodeid, str(warning_message.message)))


def pytest_terminal_summary(terminalreporter):
    """List the failed attempts of retried tests, whatever the final outcome."""
    if _FAILED_ATTEMPTS:
        terminalreporter.section('failed attempts of retried tests', yellow=True)
        for nodeid, text in _FAILED_ATTEMPTS:
            terminalreporter.line(f'{nodeid}: {text[:600]}')
