"""Shared test set-up: every test session gets its own DDS domain, on localhost only, so
parallel sessions (and other graphs on this machine) never see each other's topics."""

from __future__ import annotations

import os
import random

if "MTS_TEST_DOMAIN_FIXED" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 200))
    os.environ["MTS_TEST_DOMAIN_FIXED"] = "1"
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
