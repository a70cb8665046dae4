"""An empty listing says where the graphs are (issue 27): every graph mts starts runs on a
ROS domain of its own, so `mts topic list` on the default domain used to find nothing with
no hint. Now it names the domains held on this machine and the ros_env file that joins each."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from mts_bringup.isolation import claim, running_graphs  # noqa: E402

from tests.graph import mts  # noqa: E402


def test_an_empty_listing_names_the_running_graphs_and_how_to_join_them(tmp_path: Path) -> None:
    with claim() as held:
        env = held.write(tmp_path)
        assert any(
            g.domain_id == held.domain_id and g.env_file == str(env.resolve()) for g in running_graphs()
        )
        r = mts("node", "list", "--spin-time", "0.5")  # this session's domain: no graph runs on it
        assert r.returncode == 0 and r.stdout == "", r.stdout
        assert "nothing found on ROS domain" in r.stderr, r.stderr
        assert f"domain {held.domain_id} " in r.stderr and f"source {env.resolve()}" in r.stderr, r.stderr
        t = mts("topic", "list", "--spin-time", "0.5")
        assert t.returncode == 0 and set(t.stdout.split()) <= {"/parameter_events", "/rosout"}
        assert f"source {env.resolve()}" in t.stderr
    # released: no longer listed
    assert all(g.domain_id != held.domain_id for g in running_graphs())
