"""`mts bag info --json`, `mts bag filter` and `mts bag convert` (ros2 bag convert's output
options) on bags written here and on real rosbag2 samples; outputs read back by rosbags."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mts_core.bag.reader import read_messages
from mts_core.bag.rewrite import OutputBag, output_bags_from_yaml
from mts_core.bag.writer import BagWriter

from tests.graph import SAMPLE_BAGS

SAMPLES = SAMPLE_BAGS
T0 = 1_000_000_000
QOS = [{"reliability": "reliable", "durability": "volatile"}]


def mts(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", "bag", *args], capture_output=True, text=True, timeout=120,
        env=os.environ.copy(),
    )  # fmt: skip


@pytest.fixture(scope="module")
def typestore():  # type: ignore[no-untyped-def]
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _bag(path: Path, ts, offset_ns: int = 0) -> Path:  # type: ignore[no-untyped-def]
    """100 messages each on /chatter (String), /count (Int32) and /_hidden (String), 1 ms apart."""
    s, i32 = ts.types["std_msgs/msg/String"], ts.types["std_msgs/msg/Int32"]
    with BagWriter(path) as w:
        for topic, type_name in (("/chatter", "std_msgs/msg/String"), ("/count", "std_msgs/msg/Int32"),
                                 ("/_hidden", "std_msgs/msg/String")):  # fmt: skip
            w.add_topic(topic, type_name, QOS)
        for k in range(100):
            t = T0 + offset_ns + k * 1_000_000
            w.write("/chatter", t, t, bytes(ts.serialize_cdr(s(data=f"msg {k}"), "std_msgs/msg/String")))
            w.write("/count", t, t, bytes(ts.serialize_cdr(i32(data=k), "std_msgs/msg/Int32")))
            w.write("/_hidden", t, t, bytes(ts.serialize_cdr(s(data="h"), "std_msgs/msg/String")))
    return path


def _rosbags_read(path: Path) -> list[tuple[str, object]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as r:
        return [(c.topic, r.deserialize(raw, c.msgtype).data) for c, _, raw in r.messages()]


def test_info_json_has_the_counts_times_and_topics_of_the_text_report(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "in", typestore)
    r = mts("info", str(bag), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["message_count"] == 300 and info["starting_time_ns"] == T0
    assert info["duration_ns"] == 99_000_000 and info["end_time_ns"] == T0 + 99_000_000
    topics = {t["name"]: t for t in info["topics"]}
    assert topics["/count"]["type"] == "std_msgs/msg/Int32" and topics["/count"]["message_count"] == 100
    assert topics["/chatter"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/chatter"]["type_description_hash"].startswith("RIHS01_")
    text = mts("info", str(bag)).stdout
    assert "Messages:          300" in text


def test_filter_keeps_the_topics_and_time_range_asked_for(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "in", typestore)
    out = tmp_path / "out"
    r = mts("filter", str(bag), "-o", str(out), "--topics", "/chatter", "--start", "0.020", "--end", "0.050",
            "--compression", "zstd")  # fmt: skip
    assert r.returncode == 0, r.stderr
    got = _rosbags_read(out)  # an independent reader
    assert got == [("/chatter", f"msg {k}") for k in range(20, 51)]
    info = json.loads(mts("info", str(out), "--json").stdout)
    assert info["compression"] == "zstd" and info["starting_time_ns"] == T0 + 20_000_000
    (topic,) = info["topics"]
    assert topic["offered_qos_profiles"][0]["reliability"] == "reliable"  # the channel is kept whole


def test_filter_by_default_keeps_every_topic_but_the_hidden_one_and_excludes_by_regex(
    tmp_path: Path, typestore
) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "in", typestore)
    assert mts("filter", str(bag), "-o", str(tmp_path / "all")).returncode == 0
    assert {t for t, *_ in read_messages(tmp_path / "all")} == {"/chatter", "/count"}
    assert mts("filter", str(bag), "-o", str(tmp_path / "x"), "-x", "^/ch").returncode == 0
    assert {t for t, *_ in read_messages(tmp_path / "x")} == {"/count"}


def test_convert_merges_two_inputs_and_splits_them_across_outputs(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    a = _bag(tmp_path / "a", typestore)
    b = _bag(tmp_path / "b", typestore, offset_ns=500_000)  # interleaved with a
    opts = tmp_path / "out.yaml"
    opts.write_text(yaml.safe_dump({"output_bags": [
        {"uri": str(tmp_path / "chatter"), "storage_id": "mcap", "topics": ["/chatter"], "compression_mode": "file",
         "compression_format": "lz4"},
        {"uri": str(tmp_path / "rest"), "all_topics": True, "exclude_topics": ["/chatter"], "include_hidden_topics": True,
         "max_bagfile_size": 4096, "compression_queue_size": 1},
    ]}))  # fmt: skip
    r = mts("convert", "-i", str(a), "-i", str(b), "mcap", "-o", str(opts))
    assert r.returncode == 0, r.stderr
    chatter = list(read_messages(tmp_path / "chatter"))
    assert len(chatter) == 200 and [m[2] for m in chatter] == sorted(m[2] for m in chatter)  # merged in time
    assert json.loads(mts("info", str(tmp_path / "chatter"), "--json").stdout)["compression"] == "lz4"
    rest = json.loads(mts("info", str(tmp_path / "rest"), "--json").stdout)
    assert {t["name"]: t["message_count"] for t in rest["topics"]} == {"/count": 200, "/_hidden": 200}
    assert len(rest["files"]) > 1  # split at 4 KiB
    assert sorted(v for t, v in _rosbags_read(tmp_path / "rest") if t == "/count") == sorted(
        list(range(100)) * 2
    )


@pytest.mark.skipif(not SAMPLES.is_dir(), reason="rosbag2 samples not present")
def test_convert_of_a_real_rosbag2_bag_keeps_every_message(tmp_path: Path) -> None:
    opts = tmp_path / "out.yaml"
    opts.write_text(yaml.safe_dump({"output_bags": [{"uri": str(tmp_path / "talker"), "all_topics": True}]}))
    assert mts("convert", "-i", str(SAMPLES / "talker"), "-o", str(opts)).returncode == 0
    before = [(t, d) for t, _, _, _, d in read_messages(SAMPLES / "talker")]
    assert [(t, d) for t, _, _, _, d in read_messages(tmp_path / "talker")] == before


def test_bad_output_options_name_the_entry_and_key(tmp_path: Path) -> None:
    opts = tmp_path / "out.yaml"
    opts.write_text(yaml.safe_dump({"output_bags": [{"uri": "x", "topicz": ["/a"]}]}))
    with pytest.raises(ValueError, match=r"output_bags\[0\]: unknown key 'topicz'"):
        output_bags_from_yaml(opts)
    opts.write_text("output_bags: []\n")
    with pytest.raises(ValueError, match="needs a top-level key output_bags"):
        output_bags_from_yaml(opts)
    with pytest.raises(ValueError, match="compression_format 'gzip'"):
        OutputBag(uri="x", compression_format="gzip")
    with pytest.raises(ValueError, match="storage_id 'sqlite3'"):
        OutputBag(uri="x", storage_id="sqlite3")
    r = mts("convert", "-i", "nowhere", "-o", str(opts))  # rosbag2's bag_rewrite raises: 1
    assert r.returncode == 1 and "Traceback" not in r.stderr


def test_filter_refuses_an_existing_output_and_a_missing_input(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    bag = _bag(tmp_path / "in", typestore)
    r = mts("filter", str(bag), "-o", str(bag))
    assert r.returncode == 1 and "already exists" in r.stderr
    r = mts("filter", str(tmp_path / "missing"), "-o", str(tmp_path / "o"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
