"""Test-wide settings: hypothesis's CI profile.

With HYPOTHESIS_PROFILE=ci (set by .ci/run) the property tests draw a fixed, seeded set of
examples, so whether a landing passes CI does not depend on the draw; run locally they draw
new examples each time (hypothesis's default) and keep exploring. A property test that
fails either way is a bug to fix, not to re-run.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
