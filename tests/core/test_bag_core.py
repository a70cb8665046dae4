"""mts_core.bag without ROS: the rosbag2 MCAP layout, reading real rosbag2 bags, recover, export.

CDR payloads here are made with rosbags' serializer (pure Python), not rclpy.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.stream_reader import StreamReader
from mts_core.bag.export import export_csv
from mts_core.bag.info import bag_info
from mts_core.bag.metadata import BagMetadata
from mts_core.bag.reader import BagError, decode_messages, open_bag, read_messages
from mts_core.bag.recover import recover
from mts_core.bag.schema import SEPARATOR, interface_file, ros2msg_definition, type_description_hash
from mts_core.bag.writer import BagWriter

from tests.graph import SAMPLE_BAGS

SAMPLES = SAMPLE_BAGS
WS = Path(__file__).resolve().parents[2]

# (sample, total, {topic: count}) as counted by two independent readers (samples README)
SAMPLE_COUNTS = [
    ("talker", 20, {"/topic": 10, "/rosout": 10}),
    ("cdr_test", 7, {"/test_topic": 3, "/array_topic": 4}),
    ("test_bag_for_seek", 5, {"topic1": 5}),
    ("only_topics.mcap", 7, {"/parameter_events": 7}),
]


@pytest.fixture(scope="module")
def typestore():  # type: ignore[no-untyped-def]
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _string(ts, text: str) -> bytes:  # type: ignore[no-untyped-def]
    cls = ts.types["std_msgs/msg/String"]
    return bytes(ts.serialize_cdr(cls(data=text), "std_msgs/msg/String"))


def _write_bag(path: Path, ts, n: int = 100, **kw) -> list[tuple[int, str]]:  # type: ignore[no-untyped-def]
    sent = []
    with BagWriter(path, **kw) as w:
        w.add_topic(
            "/chatter", "std_msgs/msg/String", [{"reliability": "reliable", "durability": "volatile"}]
        )
        for i in range(n):
            t = 1_000_000_000 + i * 1_000_000
            w.write("/chatter", t, t - 5000, _string(ts, f"msg {i}"))
            sent.append((t, f"msg {i}"))
    return sent


def _records(path: Path) -> list[object]:
    with open(path, "rb") as f:
        return list(StreamReader(f, emit_chunks=False).records)


@pytest.mark.parametrize(("name", "total", "per_topic"), SAMPLE_COUNTS)
def test_reader_reads_every_real_rosbag2_sample(name: str, total: int, per_topic: dict[str, int]) -> None:
    msgs = list(read_messages(SAMPLES / name))
    assert len(msgs) == total
    for topic, count in per_topic.items():
        assert sum(1 for m in msgs if m[0] == topic) == count
    log_times = [m[2] for m in msgs]
    assert log_times == sorted(log_times)
    assert all(m[1].count("/") == 2 for m in msgs)  # 'test_msgs/BasicTypes' normalized to pkg/msg/T


@pytest.mark.parametrize(("name", "total", "per_topic"), SAMPLE_COUNTS)
def test_info_reports_counts_of_real_samples(name: str, total: int, per_topic: dict[str, int]) -> None:
    text = bag_info(SAMPLES / name)
    assert f"Messages:          {total}" in text
    for topic, count in per_topic.items():
        assert f"Topic: {topic} |" in text and f"| Count: {count} |" in text


def test_decoded_sample_values_match_the_rosbag2_test_fixture() -> None:
    # rosbag2's cdr_test writes BasicTypes with int32_value 123 on /test_topic
    values = [m[4].int32_value for m in decode_messages(SAMPLES / "cdr_test", ["/test_topic"])]
    assert values == [123, 123, 123]


@pytest.mark.parametrize("name", [s[0] for s in SAMPLE_COUNTS])
def test_export_writes_one_csv_per_topic_with_all_rows(name: str, tmp_path: Path) -> None:
    result = export_csv(SAMPLES / name, tmp_path / "csv")
    counts = dict(next(c for c in SAMPLE_COUNTS if c[0] == name)[2])
    assert {t: rows for t, (_, rows) in result.items()} == counts
    for _topic, (path, rows) in result.items():
        with open(path, newline="") as f:
            table = list(csv.DictReader(f))
        assert len(table) == rows
        assert table[0]["log_time_ns"].isdigit()


def test_export_flattens_nested_fields_and_arrays(tmp_path: Path) -> None:
    result = export_csv(SAMPLES / "cdr_test", tmp_path)
    with open(result["/array_topic"][0], newline="") as f:
        header = next(csv.reader(f))
    assert "float64_values.2" in header and "basic_types_values.0.int32_value" in header


def test_schema_text_has_rosbag2_layout_and_installed_definitions() -> None:
    # only_topics.mcap was written by rosbag2: same sections in the same order, each the .msg file
    with open(SAMPLES / "only_topics.mcap", "rb") as f:
        ref = next(
            r
            for r in StreamReader(f).records
            if getattr(r, "name", "") == "rcl_interfaces/msg/ParameterEvent"
        )
    ref_sections = ref.data.decode().split(f"\n{SEPARATOR}\n")  # type: ignore[attr-defined]
    mine = ros2msg_definition("rcl_interfaces/msg/ParameterEvent").split(f"\n{SEPARATOR}\n")
    assert [s.splitlines()[0] for s in mine[1:]] == [s.splitlines()[0] for s in ref_sections[1:]]
    assert mine[0] == interface_file("rcl_interfaces/msg/ParameterEvent", ".msg").read_text()
    for section in mine[1:]:
        head, _, body = section.partition("\n")
        assert head.startswith("MSG: ")
        assert body == interface_file(head[5:], ".msg").read_text()


def test_schema_of_project_type_includes_every_dependency() -> None:
    text = ros2msg_definition("mts_interfaces/msg/SheetState")
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert text.count(SEPARATOR) == 2


def test_type_hash_is_the_rihs01_hash_rosbag2_recorded() -> None:
    with open(SAMPLES / "only_topics.mcap", "rb") as f:
        ch = next(r for r in StreamReader(f).records if getattr(r, "topic", "") == "/parameter_events")
    assert type_description_hash("rcl_interfaces/msg/ParameterEvent") == ch.metadata["topic_type_hash"]  # type: ignore[attr-defined]
    assert type_description_hash("mts_interfaces/msg/SheetState").startswith("RIHS01_")


def test_written_file_has_the_rosbag2_storage_mcap_layout(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    _write_bag(tmp_path / "bag", typestore)
    mcap = tmp_path / "bag" / "bag_0.mcap"
    with open(mcap, "rb") as f:
        recs = list(StreamReader(f, emit_chunks=True).records)
    kinds = [type(r).__name__ for r in recs]
    assert recs[0].profile == "ros2"  # type: ignore[attr-defined]
    assert kinds[1] == "Metadata" and kinds.count("Metadata") == 2  # rosbag2 record at open and close
    assert "Chunk" in kinds and "MessageIndex" in kinds and "DataEnd" in kinds
    for k in ("Statistics", "ChunkIndex", "MetadataIndex", "SummaryOffset", "Footer"):
        assert k in kinds
    schema = next(r for r in _records(mcap) if type(r).__name__ == "Schema")
    assert schema.encoding == "ros2msg" and schema.name == "std_msgs/msg/String"  # type: ignore[attr-defined]
    channel = next(r for r in recs if type(r).__name__ == "Channel")
    assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}  # type: ignore[attr-defined]
    assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"  # type: ignore[attr-defined]
    last = [r for r in recs if type(r).__name__ == "Metadata"][-1]
    inner = BagMetadata.from_yaml(last.metadata["serialized_metadata"])  # type: ignore[attr-defined]
    assert inner.version == 9 and inner.message_count == 100


def test_metadata_yaml_is_version_9_with_qos_as_a_list(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    _write_bag(tmp_path / "bag", typestore)
    d = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert d["version"] == 9 and d["storage_identifier"] == "mcap" and d["message_count"] == 100
    tm = d["topics_with_message_count"][0]["topic_metadata"]
    assert tm["offered_qos_profiles"][0]["durability"] == "volatile"
    assert tm["type_description_hash"].startswith("RIHS01_")
    assert d["relative_file_paths"] == ["bag_0.mcap"] and d["files"][0]["message_count"] == 100
    assert d["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert d["duration"]["nanoseconds"] == 99_000_000


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_written_bag_read_back_by_rosbags_anyreader(tmp_path: Path, typestore, compression: str) -> None:  # type: ignore[no-untyped-def]
    from rosbags.highlevel import AnyReader

    sent = _write_bag(tmp_path / "bag", typestore, compression=compression)
    with AnyReader([tmp_path / "bag"], default_typestore=typestore) as r:
        got = [(t, r.deserialize(raw, c.msgtype).data) for c, t, raw in r.messages()]
    assert got == sent


def test_split_by_size_writes_several_files_read_in_order(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    sent = _write_bag(tmp_path / "bag", typestore, n=400, max_bag_size=4096, chunk_size=1024)
    meta = BagMetadata.from_yaml((tmp_path / "bag" / "metadata.yaml").read_text())
    assert len(meta.relative_file_paths) >= 3
    assert sum(f.message_count for f in meta.files) == 400
    got = [(m[2], m[4].data) for m in decode_messages(tmp_path / "bag")]
    assert got == sent


def test_recover_keeps_every_closed_chunk_of_a_crashed_file(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    w = BagWriter(tmp_path / "bag", chunk_size=2048)
    w.add_topic("/chatter", "std_msgs/msg/String")
    for i in range(500):
        w.write("/chatter", 1_000 + i, 1_000 + i, _string(typestore, f"msg {i}"))
    # what a SIGKILL leaves: closed chunks on disk, the open chunk only in memory
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    shutil.copy(w.files[0], crashed / "crashed_0.mcap")
    in_open_chunk = w._file.writer._c_msgs  # type: ignore[union-attr]
    w.close()
    with pytest.raises(BagError, match="truncated"):
        open_bag(crashed)
    report = recover(crashed)
    got = [m[4].data for m in decode_messages(report.output)]
    assert 0 < in_open_chunk < 100
    assert got == [f"msg {i}" for i in range(500 - in_open_chunk)]
    meta = BagMetadata.from_yaml((report.output / "metadata.yaml").read_text())
    assert meta.message_count == 500 - in_open_chunk


def test_recover_parses_each_channel_once_not_each_message(tmp_path: Path, typestore, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A channel's QoS YAML is parsed once per file, not per message (it was 97 % of a
    recover's time: 1.3 ms a message on 30,000 messages of three topics, now 13 us)."""
    import mts_core.bag.recover as rec

    calls = []
    real = rec.parse_qos_profiles
    monkeypatch.setattr(rec, "parse_qos_profiles", lambda text: calls.append(text) or real(text))
    sent = _write_bag(tmp_path / "bag", typestore, n=600, chunk_size=2048)
    report = recover(tmp_path / "bag")
    assert report.messages == 600 and len(calls) == 1
    assert [m[4].data for m in decode_messages(report.output)] == [text for _, text in sent]


def test_an_interrupted_recover_is_started_again_and_a_foreign_output_kept(
    tmp_path: Path, typestore, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    """Ctrl-C in the middle removes the partial output; what a kill leaves (the output with
    its in-progress marker) is redone by the next recover; a directory without the marker,
    somebody's bag, is refused and left as it was."""
    import mts_core.bag.recover as rec

    _write_bag(tmp_path / "bag", typestore, n=300, chunk_size=2048)
    out = tmp_path / "out"

    def interrupted(*_a, **_k):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(rec, "_copy", interrupted)
        with pytest.raises(KeyboardInterrupt):
            recover(tmp_path / "bag", out)
    assert not out.exists()
    out.mkdir()  # a killed recover: its partial output, marked
    (out / rec.INCOMPLETE).write_text("in progress\n")
    (out / "out_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    assert recover(tmp_path / "bag", out).messages == 300
    assert not (out / rec.INCOMPLETE).exists() and len(list(decode_messages(out))) == 300
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    with pytest.raises(BagError, match="already exists"):
        recover(tmp_path / "bag", foreign)
    assert (foreign / "keep.txt").read_text() == "mine"


def test_recover_of_a_file_cut_mid_chunk_keeps_the_chunks_before(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    _write_bag(tmp_path / "bag", typestore, n=300, chunk_size=2048)
    data = (tmp_path / "bag" / "bag_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    report = recover(cut, tmp_path / "out")
    got = [m[4].data for m in decode_messages(tmp_path / "out")]
    assert 50 < len(got) < 300
    assert got == [f"msg {i}" for i in range(len(got))]
    assert not report.files[0].complete


def test_recover_stops_at_a_chunk_whose_bytes_changed_on_disk(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    """Chunks carry their CRC: an uncompressed chunk with one flipped byte is refused by the
    scan, which keeps every chunk before it (without the CRC the damaged message would be
    recovered silently)."""
    _write_bag(tmp_path / "bag", typestore, n=300, chunk_size=2048)
    path = tmp_path / "bag" / "bag_0.mcap"
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if type(r).__name__ == "Chunk"]
    assert len(chunks) >= 4 and all(c.uncompressed_crc != 0 for c in chunks)  # type: ignore[attr-defined]
    data = bytearray(path.read_bytes())
    # flip one byte of a message's text inside the third chunk
    third = bytes(chunks[2].data)  # type: ignore[attr-defined]
    at = data.index(third) + third.index(b"msg ") + 4
    data[at] ^= 0x01
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    report = recover(damaged, tmp_path / "out")
    got = [m[4].data for m in decode_messages(tmp_path / "out")]
    assert "CRC" in report.files[0].problem or "crc" in report.files[0].problem.lower()
    assert 0 < len(got) < 300 and got == [f"msg {i}" for i in range(len(got))]


def _mts(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", *args],
        capture_output=True,
        text=True,
        env=os.environ.copy(),
        timeout=60,
    )


def test_info_and_play_on_truncated_or_garbage_files_give_a_clear_error(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    _write_bag(tmp_path / "bag", typestore)
    data = (tmp_path / "bag" / "bag_0.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:3000])
    (tmp_path / "junk.mcap").write_bytes(b"this is not a bag" * 10)
    corrupt = bytearray(data)
    corrupt[200:400] = b"\xff" * 200
    (tmp_path / "corrupt.mcap").write_bytes(bytes(corrupt))
    for name, expect in [
        ("cut.mcap", "truncated"),
        ("junk.mcap", "not an MCAP file"),
        ("corrupt.mcap", "corrupt"),
    ]:
        for verb in ("info", "play"):
            r = _mts("bag", verb, str(tmp_path / name))
            assert r.returncode == 1, (verb, name, r.stdout, r.stderr)
            assert expect in r.stderr and "Traceback" not in r.stderr, (verb, name, r.stderr)
    r = _mts("bag", "info", str(tmp_path / "nothing_here"))  # rosbag2's argparse path check: 2
    assert r.returncode == 2 and "Bag path '" in r.stderr and "nothing_here' does not exist!" in r.stderr


def test_cli_recover_then_info_reports_the_recovered_messages(tmp_path: Path, typestore) -> None:  # type: ignore[no-untyped-def]
    _write_bag(tmp_path / "bag", typestore, n=300, chunk_size=2048)
    data = (tmp_path / "bag" / "bag_0.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "cut_0.mcap").write_bytes(data[: len(data) - 400])
    r = _mts("bag", "recover", str(tmp_path / "cut"))
    assert r.returncode == 0, r.stderr
    info = _mts("bag", "info", str(tmp_path / "cut_recovered"))
    assert info.returncode == 0 and "Topic: /chatter" in info.stdout
