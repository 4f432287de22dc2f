"""Test-wide settings: under CI the property-based tests are derandomised, so a run is reproducible
(locally they explore new examples every run)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
