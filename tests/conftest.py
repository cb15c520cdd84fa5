"""Test-wide settings: the property tests draw the same examples on every run, so that CI cannot
fail at random; ``HYPOTHESIS_PROFILE=explore`` draws fresh ones (and keeps failures found)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
