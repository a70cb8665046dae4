"""Shared test set-up: every test session gets a DDS domain of its own, on localhost only, so
parallel sessions (and experiments or `mts launch` graphs on this machine) never see each
other's topics. The same claim as every run's (mts_bringup.isolation: a free domain id,
locked for the session's life), and the DDS profile every graph's processes get
(config/fastdds.xml)."""

from __future__ import annotations

import os

from mts_bringup.isolation import claim, dds_profile_env

# each pytest-xdist worker is a session of its own (its processes inherit its claim)
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if os.environ.get("MTS_TEST_DOMAIN_FIXED") != _WORKER:
    SESSION_DOMAIN = claim()  # held (its lock open) until the session ends
    SESSION_DOMAIN.apply()
    os.environ["MTS_TEST_DOMAIN_FIXED"] = _WORKER
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# the processes the tests start get the graph's DDS profile, as mts launch gives its own
os.environ.update(dds_profile_env())

MARKERS = (
    "graph: starts real ROS 2 processes and talks DDS",
    "slow: takes more than a few seconds",
    "realtime: asserts wall-clock figures (latency, rates); `mts test` runs these alone, after the rest",
)


def pytest_configure(config) -> None:
    """The markers, here rather than in pyproject.toml, so the packages' `colcon test` runs
    (their setup.cfg is their configuration file) know them too."""
    for line in MARKERS:
        config.addinivalue_line("markers", line)


def pytest_collection_modifyitems(config, items) -> None:
    """A test that starts real ROS 2 processes and fails is run once more (``R`` in the
    summary; pytest-rerunfailures), as ROS 2's CI retests its launch tests: once in a few
    hundred new participants, Fast DDS matches a reader that then hears nothing (docs/
    reliability.md, "Known limits"); a regression fails twice. Pure tests are not
    retried: a number that changes between two runs is a bug."""
    import pytest

    for item in items:
        if item.get_closest_marker("graph") and not item.get_closest_marker("flaky"):
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=2))


_RERUN_FAILURES: list[tuple[str, str]] = []  # (test, the end of its failure) of each first run that was rerun


def pytest_runtest_logreport(report) -> None:
    """Keep why a rerun test failed its first time (pytest-rerunfailures reports only its
    name): the summary prints it, so a flake leaves its reason in CI's log."""
    if getattr(report, "outcome", "") == "rerun":
        text = getattr(report, "longreprtext", "") or str(report.longrepr)
        _RERUN_FAILURES.append((report.nodeid, "\n".join(text.splitlines()[-25:])))


def pytest_terminal_summary(terminalreporter) -> None:
    for nodeid, text in _RERUN_FAILURES:
        terminalreporter.write_sep("-", f"first failure of the rerun {nodeid}")
        terminalreporter.write_line(text)


def pytest_sessionfinish(session, exitstatus) -> None:
    """This session's graph daemon (started by a listing of a test) ends with the session."""
    from mts_bringup.rostools import daemon

    daemon.stop()
