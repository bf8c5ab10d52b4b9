"""
Test-wide settings.

Every pytest process gets its own ROS 2 domain and localhost-only discovery,
so node tests never talk to other runs.
"""
import os

os.environ['ROS_DOMAIN_ID'] = str(110 + os.getpid() % 100)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

# Property-based tests: `make test` (and CI) runs a fixed, derandomized set of
# examples, so a run is repeatable and a red CI is a regression, not a new draw;
# `pytest --hypothesis-profile=explore` draws fresh examples to hunt for new
# failures (add what it finds as an @example).
from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile('repeatable', derandomize=True, print_blob=True)
_hsettings.register_profile('explore', derandomize=False, max_examples=1000)
_hsettings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'repeatable'))
