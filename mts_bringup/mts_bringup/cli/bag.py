"""``mts bag``: record, play, info, recover and export rosbag2 MCAP bags (no rosbag2 needed).

  mts bag record [-o DIR] [-s mcap] [-a | --topics T ... | TOPIC ... | -e REGEX] [--exclude-regex REGEX]
                 [-b BYTES] [-d S] [--compression-mode file --compression-format zstd]
                 [--max-cache-size BYTES] [--start-paused] [--use-sim-time] [--node-name NAME] ...
  mts bag play BAG [-r R] [-l] [--start-offset S] [--topics T ...] [-e REGEX] [-x REGEX] [--exclude-topics T ...]
                   [--remap A:=B] [--clock [HZ]] [-d S] [--playback-duration S] [-p] [--node-name NAME]
                   [--disable-keyboard-controls]   (in a terminal: SPACE pause/resume, RIGHT (or s) next, UP/DOWN rate)
                   node rosbag2_player, services as rosbag2's: pause resume toggle_paused is_paused
                   get_rate set_rate play_next burst seek (rosbag2_interfaces)
  mts bag info BAG [-t] [-v] [--json]
  mts bag filter BAG ... -o DIR [--topics T ...] [-e REGEX] [-x REGEX] [--start S] [--end S] [--compression zstd]
  mts bag convert -i BAG [-i BAG ...] -o OUTPUT_OPTIONS.yaml     (as ros2 bag convert)
  mts bag recover BAG [-o DIR]
  mts bag export BAG --csv DIR [--topics T ...]

BAG is a bag directory (metadata.yaml + .mcap files) or a single .mcap file. What `record`
writes is what `ros2 bag record -s mcap` writes on Jazzy; real rosbag2, Foxglove, rosbags
and @mcap/core read it. record and play run the bag_recorder / bag_player node in this
process (Ctrl-C stops recording and closes the bag cleanly).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

from mts_bringup.errors import CliError, UsageError, guarded, refused


class BagRefused(CliError):
    """A request rosbag2 refuses after parsing it (its verb returns the error string, which
    ros2cli's main passes to sys.exit): the message on stderr, exit 1."""


def _ros_args(params: dict[str, Any], ns: str) -> list[str]:
    """The ``--ros-args`` a node is started with: its namespace, then ``-p NAME:=VALUE`` per
    parameter, each value spelt so that the node reads it with its Python type."""
    args = ["--ros-args"]
    if ns:
        args += ["-r", f"__ns:={ns}"]
    for k, v in params.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, (int, float)):
            text = repr(v)
        else:
            text = json.dumps(v)  # JSON is YAML: strings and lists arrive typed and unmangled
        args += ["-p", f"{k}:={text}"]
    return args


def _run_node(
    node_main: Callable[[list[str]], Any],
    name: str,
    ns: str,
    params: dict[str, Any],
    given: dict[str, Any],
    remaps: list[str] | None = None,
) -> int:
    """Run a node's ``main`` in this process (record and play: the node does the work) with
    ``params`` and those of ``given`` that were given (not empty or None; 0 counts as
    given): a parameter left out keeps the node's default, and an empty list would have no
    ROS type."""
    params = params | {k: v for k, v in given.items() if v is not None and v != "" and v != []}
    return int(node_main([name, *_ros_args(params, ns), *(remaps or [])]) or 0)


def _existing_bag(value: str) -> str:
    """ros2bag's check_path_exists: a path that is not there is refused by argparse (exit 2)."""
    if not Path(value).exists():
        raise argparse.ArgumentTypeError(f"Bag path '{value}' does not exist!")
    return value


def _add_bag_argument(p: argparse.ArgumentParser, must_exist: bool = False) -> None:
    """The bag a verb reads; ``must_exist`` for rosbag2's own verbs (info, play: its standard
    reader argument checks the path at parse time)."""
    p.add_argument("bag", type=_existing_bag if must_exist else str, help="bag directory or .mcap file")


def _add_compression_argument(p: argparse.ArgumentParser, help_: str = "MCAP chunk compression") -> None:
    """The chunk compression of the bag a verb writes (``--compression none`` writes none)."""
    p.add_argument("--compression", choices=["none", "zstd", "lz4"], default="none", help=help_)


STORAGES = ("mcap",)  # the storage plugins here: the MCAP writer only
COMPRESSION_MODES = ("none", "file", "message")  # rosbag2's choices
COMPRESSION_FORMATS = ("zstd",)  # rosbag2's registered compressors (rosbag2_compression_zstd)
RECORDER_NODE = "rosbag2_recorder"  # rosbag2's default --node-name
PLAYER_NODE = "rosbag2_player"  # ros2 bag play's node (rosbag2_transport's Player)


def _non_negative(value: str) -> float:
    """ros2bag's positive_float (a misnomer: it takes 0): a number >= 0, else argparse's exit 2."""
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number") from None
    if not v >= 0:  # NaN too
        raise argparse.ArgumentTypeError(f"value must be non-negative, got {value}")
    return v


def _check_regexes(*flags: tuple[str, str]) -> None:
    """Each (flag, value) a regular expression, else BagRefused naming it (exit 1: rosbag2's
    recorder and reader throw std::regex_error, a RuntimeError, out of the verb)."""
    import re

    for flag, regex in flags:
        try:
            re.compile(regex)
        except re.error as e:
            raise BagRefused(f"{flag} {regex!r}: not a regular expression ({e})") from None


def _storage(value: str) -> str:
    """-s: rosbag2 lets argparse refuse a storage with no plugin installed (exit 2)."""
    if value not in STORAGES:
        raise argparse.ArgumentTypeError(
            f"{value!r}: no such storage plugin here; this recorder writes MCAP only (-s mcap)"
        )
    return value


def _record_arguments(p: argparse.ArgumentParser) -> None:
    """``ros2 bag record``'s options on Jazzy (ros2bag/verb/record.py), and a few of mts's own."""
    p.add_argument(
        "-o", "--output", default="", help="bag directory to create (default rosbag2_<date>-<time>)"
    )
    p.add_argument(
        "-s",
        "--storage",
        default="mcap",
        type=_storage,
        help="storage plugin: mcap (the only one here, as rosbag2's default on Jazzy)",
    )
    topics = p.add_mutually_exclusive_group()
    topics.add_argument(
        "topics_positional", nargs="*", default=[], metavar="TOPIC",
        help="topics to record (relative names resolve in --ns; rosbag2 deprecates the positional form)",
    )  # fmt: skip
    topics.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="topics to record")
    p.add_argument(
        "-a",
        "--all",
        action="store_true",
        help="record every topic (overrides --topics and -e; also the default without topics or -e)",
    )
    p.add_argument(
        "-e", "--regex", default="", help="also record topics whose absolute name contains a match of REGEX"
    )
    p.add_argument(
        "-x",
        "--exclude-regex",
        "--exclude",
        dest="exclude",
        default="",
        metavar="REGEX",
        help="never record topics whose absolute name contains a match of REGEX",
    )
    p.add_argument(
        "--compression-mode",
        default="none",
        choices=COMPRESSION_MODES,
        help="file or message: the bag's data compressed with --compression-format (default zstd) "
        "as MCAP chunk compression, which every MCAP reader undoes (as `mts bag convert` maps it)",
    )
    p.add_argument(
        "--compression-format",
        default="",
        choices=COMPRESSION_FORMATS,
        help="compression algorithm (needs --compression-mode)",
    )
    _add_compression_argument(p, "MCAP chunk compression (mts's own spelling; lz4 too)")
    p.add_argument(
        "-b",
        "--max-bag-size",
        type=int,
        default=0,
        metavar="BYTES",
        help="split into a new .mcap file after BYTES bytes (0 = never; minimum 1024)",
    )
    p.add_argument(
        "-d",
        "--max-bag-duration",
        type=float,
        default=0.0,
        metavar="S",
        help="split into a new .mcap file after S seconds of log time (0 = never)",
    )
    p.add_argument(
        "--max-cache-size",
        type=int,
        default=None,
        metavar="BYTES",
        help="bytes of messages held in memory before they are written: the MCAP chunk size "
        "(default 786432; 0 = the smallest chunk, 1024 B; at most 1 GiB). --flush-interval "
        "bounds the time a message stays in memory",
    )
    p.add_argument(
        "--flush-interval",
        type=float,
        default=0.5,
        metavar="S",
        help="write and flush an open chunk at most S seconds after its first message: "
        "the most a crash can lose (default 0.5 s)",
    )
    p.add_argument(
        "--discovery-period",
        type=float,
        default=0.5,
        metavar="S",
        help="look for new topics every S seconds (default 0.5 s)",
    )
    p.add_argument(
        "--start-paused", action="store_true", help="drop messages until NODE_NAME/pause false is called"
    )
    p.add_argument(
        "--use-sim-time", action="store_true", help="stamp log_time with /clock instead of receive time"
    )
    p.add_argument(
        "--node-name",
        default=RECORDER_NODE,
        help="the recorder node's name, its services under it (default %(default)s, as rosbag2's)",
    )
    p.add_argument("--ns", default="", help="node namespace, e.g. /rig (relative topics resolve in it)")


def _contains(regex: str) -> str:
    """rosbag2's -e/--exclude-regex match anywhere in the name (std::regex_search); the
    recorder's parameters match the whole name: the same set, as a full match."""
    return f".*(?:{regex}).*" if regex else ""


def _record(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Record topics into a rosbag2 MCAP bag (the bag_recorder node in this process, named
    rosbag2_recorder unless --node-name says otherwise)."""

    from rclpy.exceptions import InvalidNodeNameException
    from rclpy.validate_node_name import validate_node_name

    topics = list(a.topics or a.topics_positional)
    # rosbag2's own refusals of a sound command line (validate_parsed_arguments) print an error
    # and return it: exit 1
    output = a.output or datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
    if Path(output).is_dir():
        raise BagRefused(f"Output folder '{output}' already exists.")
    if a.compression_format and a.compression_mode == "none":
        raise BagRefused("Invalid choice: Cannot specify compression format without a compression mode.")
    # either mode is MCAP chunk compression, as `mts bag convert` maps rosbag2's
    # compression_mode: the writer compresses chunks of messages (every MCAP reader undoes
    # it), neither each message nor the closed file
    compression = a.compression
    if a.compression_mode != "none":
        if compression != "none" and compression != (a.compression_format or "zstd"):
            p.error(
                f"--compression {compression} and --compression-format {a.compression_format}: choose one"
            )
        compression = a.compression_format or "zstd"
    _check_regexes(("--regex", a.regex), ("--exclude-regex", a.exclude))
    from mts_core.bag.writer import MIN_SPLIT_SIZE

    if a.max_bag_size < 0 or 0 < a.max_bag_size < MIN_SPLIT_SIZE:  # rosbag2's writer throws: 1
        raise BagRefused(
            f"--max-bag-size {a.max_bag_size}: must be 0 (no split) or at least {MIN_SPLIT_SIZE} bytes"
        )
    if a.max_bag_duration < 0:
        raise BagRefused(f"--max-bag-duration {a.max_bag_duration}: must be 0 (no split) or positive")
    if a.max_cache_size is not None and not 0 <= a.max_cache_size <= 1 << 30:  # rosbag2: uint64, 1
        raise BagRefused(f"--max-cache-size {a.max_cache_size}: must be 0 to {1 << 30} bytes")
    try:
        validate_node_name(a.node_name)
    except InvalidNodeNameException as e:
        raise BagRefused(f"--node-name {a.node_name!r}: {e}") from None
    regex = a.regex
    if a.all:  # rosbag2's warnings, on stdout as it prints them
        if topics:
            print("[WARN] [ros2bag]: --all or --all-topics will override --topics")
        if regex:
            print("[WARN] [ros2bag]: --all, --all-topics or --all-services will override --regex")
        topics, regex = [], ""
    params: dict[str, Any] = {
        "output": output,
        "all": True,
        "compression": compression,
        "max_bag_size": a.max_bag_size,
        "max_bag_duration": a.max_bag_duration,
        "flush_interval": a.flush_interval,
        "discovery_period": a.discovery_period,
        "start_paused": a.start_paused,
        "use_sim_time": a.use_sim_time,
    }
    given = {
        "topics": topics,
        "regex": _contains(regex),
        "exclude": _contains(a.exclude),
        "max_cache_size": a.max_cache_size,
    }
    from mts_nodes.bag_recorder import main as recorder_main

    # the remap names only the recorder (its readers' companion node keeps its own name)
    remap = ["-r", f"bag_recorder:__node:={a.node_name}"]
    return _run_node(recorder_main, "mts_bag_record", a.ns, params, given, remap)


def _play_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p, must_exist=True)
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    p.add_argument("-l", "--loop", action="store_true", help="start over at the end")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--topics", nargs="+", default=[], help="play only these topics")
    p.add_argument(
        "-e",
        "--regex",
        default="",
        help="also play topics whose whole name matches REGEX (as rosbag2's reader)",
    )
    p.add_argument(
        "-x", "--exclude-regex", default="", help="do not play topics whose whole name matches REGEX"
    )
    p.add_argument(
        "--exclude-topics", nargs="+", default=[], metavar="TOPIC", help="do not play these topics"
    )
    p.add_argument("--remap", "-m", nargs="+", default=[], metavar="FROM:=TO", help="rename topics")
    p.add_argument(
        "-d",
        "--delay",
        type=_non_negative,
        default=0.0,
        metavar="S",
        help="wait S seconds before playing (each loop)",
    )
    p.add_argument(
        "--playback-duration",
        type=float,
        default=-1.0,
        metavar="S",
        help="play S seconds of the bag from the start (negative, the default: all of it)",
    )
    p.add_argument(
        "--clock",
        nargs="?",
        type=float,
        const=40.0,
        default=0.0,
        metavar="HZ",
        help="publish /clock at HZ (40 Hz when given without a value, as ros2 bag play)",
    )
    p.add_argument(
        "-p",
        "--start-paused",
        action="store_true",
        help="start paused: rosbag2_player/resume (or SPACE) plays",
    )
    p.add_argument(
        "--disable-keyboard-controls",
        action="store_true",
        help="do not read SPACE (pause/resume), RIGHT or s (step), UP/DOWN (rate) from the terminal",
    )
    p.add_argument("--ns", default="", help="node namespace (its services live there)")
    p.add_argument("--node-name", default=PLAYER_NODE, help="the player node's name (default %(default)s)")


def _play(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Replay a bag paced by its log time (the bag_player node in this process, named
    rosbag2_player as ros2 bag play's)."""
    from mts_core.bag.reader import open_bag

    open_bag(a.bag).info()  # a bag that cannot be read stops here (main: exit 1)
    if a.rate <= 0:
        raise UsageError(f"--rate {a.rate} must be positive")
    params: dict[str, Any] = {
        "bag": a.bag,
        "rate": a.rate,
        "loop": a.loop,
        "start_offset": a.start_offset,
        "clock": a.clock > 0,
        "start_paused": a.start_paused,
        "keyboard_controls": not a.disable_keyboard_controls and sys.stdin.isatty(),
        "delay": a.delay,
        "playback_duration": max(a.playback_duration, -1.0),
    }
    _check_regexes(("--regex", a.regex), ("--exclude-regex", a.exclude_regex))
    given = {
        "clock_rate": a.clock if a.clock > 0 else None,
        "topics": list(a.topics),
        "remap": list(a.remap),
        "regex": a.regex,
        "exclude_regex": a.exclude_regex,
        "exclude_topics": list(a.exclude_topics),
    }
    from mts_nodes.bag_player import main as player_main

    remap = ["-r", f"bag_player:__node:={a.node_name}"]
    return _run_node(player_main, "mts_bag_play", a.ns, params, given, remap)


def _info_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p, must_exist=True)
    p.add_argument("-t", "--topic-name", action="store_true", help="only the topic names (not services)")
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="each service with its request and response counts (reads the service events)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="the same as one JSON object (times in ns, sizes in bytes, each topic with its QoS and hash)",
    )


def _service_counts(bag: str, topics: list[str]) -> dict[str, tuple[int, int]]:
    """Service event topic -> (requests, responses), as rosbag2_cpp Info::read_service_info
    counts them: each event's ServiceEventInfo (the head of every Name_Event message) read,
    a request or response counted once per (client GID, sequence number) however many of
    its sent/received events were recorded."""
    from mts_core.bag.reader import read_messages
    from rclpy.serialization import deserialize_message
    from service_msgs.msg import ServiceEventInfo as Info

    seen: dict[str, tuple[set[tuple[bytes, int]], set[tuple[bytes, int]]]] = {
        n: (set(), set()) for n in topics
    }
    for topic, _, _, _, raw in read_messages(bag, topics):
        info = deserialize_message(raw, Info)
        key = (bytes(info.client_gid), int(info.sequence_number))
        if info.event_type in (Info.REQUEST_SENT, Info.REQUEST_RECEIVED):
            seen[topic][0].add(key)
        elif info.event_type in (Info.RESPONSE_SENT, Info.RESPONSE_RECEIVED):
            seen[topic][1].add(key)
    return {n: (len(req), len(res)) for n, (req, res) in seen.items()}


def _info(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """What `ros2 bag info` shows: files, size, duration, start/end, counts per topic, in the
    order rosbag2 lists the topics (metadata.yaml's)."""
    from mts_core.bag.info import format_info, info_dict, is_service_event, topic_names
    from mts_core.bag.reader import open_bag

    info = open_bag(a.bag).info(order="rosbag2")
    if a.json:
        print(json.dumps(info_dict(info), indent=2))
        return 0
    if a.topic_name and a.verbose:  # rosbag2's warning, on stdout as it prints it
        print("Warning! You have set both the '-t' and '-v' parameters. The '-t' parameter will be ignored.")
    if a.verbose:
        events = [t.name for t in info.topics if is_service_event(t.name, t.type)]
        print(format_info(info, _service_counts(a.bag, events)))
    elif a.topic_name:
        for name in topic_names(info):
            print(name)
    else:
        print(format_info(info))
    return 0


def _filter_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", nargs="+", help="input bag directories or .mcap files (several are merged)")
    p.add_argument("-o", "--output", required=True, help="new bag directory")
    p.add_argument("--topics", nargs="+", default=[], help="keep these topics (default: all)")
    p.add_argument("-e", "--regex", default="", help="keep topics whose name matches REGEX (searched)")
    p.add_argument("--exclude-topics", nargs="+", default=[], help="drop these topics")
    p.add_argument("-x", "--exclude-regex", default="", help="drop topics whose name matches REGEX")
    p.add_argument(
        "--start", type=float, default=None, metavar="S", help="s after the bag's first message: drop earlier"
    )
    p.add_argument(
        "--end", type=float, default=None, metavar="S", help="s after the bag's first message: drop later"
    )
    _add_compression_argument(p)
    p.add_argument(
        "--max-bag-size", type=int, default=0, metavar="B", help="bytes: split files at this size (0: never)"
    )
    p.add_argument(
        "--max-bag-duration",
        type=float,
        default=0.0,
        metavar="S",
        help="s: split files after this (0: never)",
    )


def _filter(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """A new bag with some of a bag's topics, a time range, other compression or file splits
    (one output of `mts bag convert`, from options on the command line)."""
    from mts_core.bag.reader import open_bag
    from mts_core.bag.rewrite import OutputBag, rewrite

    for name in ("start", "end"):
        v = getattr(a, name)
        if v is not None and not (v >= 0 and v == v and v != float("inf")):
            p.error(f"--{name} {v}: must be a finite number of seconds >= 0")
    # errors are main's: exit 2 for a bad value, 1 for a bag that cannot be read
    t0 = min(open_bag(b).info().starting_time_ns for b in a.bag)
    out = OutputBag(
        uri=a.output,
        all_topics=not a.topics and not a.regex,
        all_services=not a.topics and not a.regex,
        topics=a.topics,
        regex=a.regex,
        exclude_topics=a.exclude_topics,
        exclude_regex=a.exclude_regex,
        start_time_ns=None if a.start is None else t0 + round(a.start * 1e9),
        end_time_ns=None if a.end is None else t0 + round(a.end * 1e9),
        compression_format="" if a.compression == "none" else a.compression,
        max_bagfile_size=a.max_bag_size,
        max_bagfile_duration=a.max_bag_duration,
    )
    (report,) = rewrite(a.bag, [out])
    print(report.summary())
    return 0


def _convert_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-i", "--input", required=True, action="append", nargs="+", metavar=("URI", "STORAGE_ID"),
        help="an input bag (and optionally its storage id, mcap); may be given more than once",
    )  # fmt: skip
    p.add_argument("-o", "--output-options", required=True, help="YAML file of output_bags")


def _convert(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """As `ros2 bag convert`: merge input bags into, or split them across, output bags described
    by an options file (top-level key output_bags: a list of rosbag2
    StorageOptions/RecordOptions entries: uri, topics, all_topics, regex, exclude_topics,
    start_time_ns, end_time_ns, compression_format, max_bagfile_size, ...; docs/bags.md)."""
    from mts_core.bag.rewrite import output_bags_from_yaml, rewrite

    # rosbag2's convert checks nothing at parse time: a bad --input, a missing bag or a bad
    # options file ends it with 1 (bag_rewrite's RuntimeError)
    inputs = []
    for item in a.input:
        if len(item) > 2 or (len(item) == 2 and item[1] != "mcap"):
            raise BagRefused(f"--input {' '.join(item)}: takes a URI and optionally the storage id mcap")
        inputs.append(item[0])
    try:
        reports = rewrite(inputs, output_bags_from_yaml(a.output_options))
    except ValueError as e:
        raise BagRefused(str(e)) from None
    for r in reports:
        print(r.summary())
    return 0


def _recover_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p)
    p.add_argument("-o", "--output", default=None, help="new bag directory (default <bag>_recovered)")
    _add_compression_argument(p, "chunk compression")


def _recover(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Rebuild a truncated bag (e.g. a recorder killed mid-run) as a complete, indexed bag with
    metadata.yaml. Every complete chunk is kept; only the chunk open at the crash (at most one
    flush interval) is lost."""
    from mts_core.bag.recover import recover

    report = recover(a.bag, a.output, a.compression)
    print(report.summary())
    return 0


def _export_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p)
    p.add_argument("--csv", required=True, metavar="DIR", help="directory for the CSV files (created)")
    p.add_argument("--topics", nargs="+", default=None, help="export only these topics")
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier export in DIR (else DIR is refused)"
    )


def _export(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """One CSV file per topic, fields flattened (header.stamp.sec, position.0, ...); times in ns
    and s."""
    from mts_core.bag.export import export_csv

    from mts_bringup.outputs import fresh_output

    # no CSV of an earlier export left beside this one's (refused: UsageError, exit 2)
    fresh_output(Path(a.csv), a.overwrite, "--csv", entries=("*.csv",), what="an export")
    result = export_csv(a.bag, a.csv, a.topics)
    for topic, (path, rows) in sorted(result.items()):
        print(f"{topic}: {rows} rows -> {path}")
    return 0


# verb -> (its arguments, what it does), as ros2cli's verb extensions are made: each verb has
# its own parser, ``mts bag VERB``, whose description is the docstring of what the verb does
Verb = tuple[
    Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace, argparse.ArgumentParser], int]
]
COMMANDS: dict[str, Verb] = {
    "record": (_record_arguments, _record),
    "play": (_play_arguments, _play),
    "info": (_info_arguments, _info),
    "filter": (_filter_arguments, _filter),
    "convert": (_convert_arguments, _convert),
    "recover": (_recover_arguments, _recover),
    "export": (_export_arguments, _export),
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    verb = argv[0]
    if verb not in COMMANDS:
        return refused("bag", f"unknown command {verb!r} (one of {', '.join(COMMANDS)})")
    from mts_core.bag.export import TopicNotInBag
    from mts_core.bag.reader import BagError

    add_arguments, run = COMMANDS[verb]
    # usage and errors name `mts bag VERB`, as each ros2 bag verb's do; the run gets the parser
    # too, for the checks argparse cannot make
    p = argparse.ArgumentParser(
        prog=f"mts bag {verb}",
        description=" ".join((run.__doc__ or "").split()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(p)
    # rosbag2's verbs (record, play, info, convert) answer as ros2bag does: 2 for what argparse
    # refuses, 1 for what the verb refuses or fails at; mts's own (filter, recover, export):
    # a bad value or a topic the bag lacks is the request's fault (2), a bag that cannot be
    # read or written is the run's (1). No traceback either way
    # (TopicNotInBag is a BagError: usage is checked first; BagRefused is a CliError, 1)
    return guarded(
        f"bag {verb}",
        lambda: run(p.parse_args(argv[1:]), p),
        usage=(ValueError, TopicNotInBag),
        failed=(BagError,),
    )
