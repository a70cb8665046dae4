"""``mts bag``: record, play, info, recover and export rosbag2 MCAP bags (no rosbag2 needed).

  mts bag record [-o DIR] [-a | TOPIC ... | -e REGEX] [-x REGEX] [--compression zstd] ...
  mts bag play BAG [--rate R] [--loop] [--start-offset S] [--topics T ...] [--remap A:=B] [--clock HZ]
                   [--disable-keyboard-controls]   (in a terminal: SPACE pause/resume, s step, UP/DOWN rate)
  mts bag info BAG [--json]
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
from pathlib import Path
from typing import Any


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
    node_main: Callable[[list[str]], Any], name: str, ns: str, params: dict[str, Any], given: dict[str, Any]
) -> int:
    """Run a node's ``main`` in this process (record and play: the node does the work) with
    ``params`` and those of ``given`` that were given (not empty): a parameter left out keeps
    the node's default, and an empty list would have no ROS type."""
    params = params | {k: v for k, v in given.items() if v}
    return int(node_main([name, *_ros_args(params, ns)]) or 0)


def _add_bag_argument(p: argparse.ArgumentParser) -> None:
    """The bag a verb reads (ros2bag's standard reader argument)."""
    p.add_argument("bag", help="bag directory or .mcap file")


def _add_compression_argument(p: argparse.ArgumentParser, help_: str = "MCAP chunk compression") -> None:
    """The chunk compression of the bag a verb writes (``--compression none`` writes none)."""
    p.add_argument("--compression", choices=["none", "zstd", "lz4"], default="none", help=help_)


def _record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("topics", nargs="*", help="topics to record (relative names resolve in --ns)")
    p.add_argument(
        "-o", "--output", default="", help="bag directory to create (default rosbag2_<date>-<time>)"
    )
    p.add_argument(
        "-a", "--all", action="store_true", help="record every topic (the default without topics/-e)"
    )
    p.add_argument(
        "-e", "--regex", default="", help="also record topics whose absolute name fully matches REGEX"
    )
    p.add_argument("-x", "--exclude", default="", help="never record topics fully matching REGEX")
    _add_compression_argument(p)
    p.add_argument(
        "--max-bag-size",
        type=int,
        default=0,
        metavar="BYTES",
        help="split into a new .mcap file after BYTES bytes (0 = never; minimum 1024)",
    )
    p.add_argument(
        "--max-bag-duration",
        type=float,
        default=0.0,
        metavar="S",
        help="split into a new .mcap file after S seconds of log time (0 = never)",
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
    p.add_argument("--start-paused", action="store_true", help="drop messages until bag_recorder/pause false")
    p.add_argument("--ns", default="", help="node namespace, e.g. /rig (relative topics resolve in it)")
    p.add_argument(
        "--use-sim-time", action="store_true", help="stamp log_time with /clock instead of receive time"
    )


def _record(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Record topics into a rosbag2 MCAP bag (the bag_recorder node in this process)."""
    params: dict[str, Any] = {
        "output": a.output,
        "all": True,
        "compression": a.compression,
        "max_bag_size": a.max_bag_size,
        "max_bag_duration": a.max_bag_duration,
        "flush_interval": a.flush_interval,
        "discovery_period": a.discovery_period,
        "start_paused": a.start_paused,
        "use_sim_time": a.use_sim_time,
    }
    given = {"topics": list(a.topics), "regex": a.regex, "exclude": a.exclude}
    from mts_nodes.bag_recorder import main as recorder_main

    return _run_node(recorder_main, "mts_bag_record", a.ns, params, given)


def _play_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p)
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    p.add_argument("-l", "--loop", action="store_true", help="start over at the end")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--topics", nargs="+", default=[], help="play only these topics")
    p.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="rename topics")
    p.add_argument(
        "--clock",
        nargs="?",
        type=float,
        const=100.0,
        default=0.0,
        metavar="HZ",
        help="publish /clock at HZ (default 100 Hz when given without a value)",
    )
    p.add_argument("--start-paused", action="store_true", help="wait for bag_player/resume (or SPACE)")
    p.add_argument(
        "--disable-keyboard-controls",
        action="store_true",
        help="do not read SPACE (pause/resume), s (step), UP/DOWN (rate) from the terminal",
    )
    p.add_argument("--ns", default="", help="node namespace (its services live there)")


def _play(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Replay a bag paced by its log time (the bag_player node in this process)."""
    from mts_core.bag.reader import open_bag

    open_bag(a.bag).info()  # a bag that cannot be read stops here (main: exit 1)
    if a.rate <= 0:
        print(f"mts bag play: --rate {a.rate} must be positive", file=sys.stderr)
        return 2
    params: dict[str, Any] = {
        "bag": a.bag,
        "rate": a.rate,
        "loop": a.loop,
        "start_offset": a.start_offset,
        "clock": a.clock > 0,
        "start_paused": a.start_paused,
        "keyboard_controls": not a.disable_keyboard_controls and sys.stdin.isatty(),
    }
    given = {"clock_rate": a.clock if a.clock > 0 else None, "topics": list(a.topics), "remap": list(a.remap)}
    from mts_nodes.bag_player import main as player_main

    return _run_node(player_main, "mts_bag_play", a.ns, params, given)


def _info_arguments(p: argparse.ArgumentParser) -> None:
    _add_bag_argument(p)
    p.add_argument(
        "--json",
        action="store_true",
        help="the same as one JSON object (times in ns, sizes in bytes, each topic with its QoS and hash)",
    )


def _info(a: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """What `ros2 bag info` shows: files, size, duration, start/end, counts per topic."""
    from mts_core.bag.info import bag_info, info_dict
    from mts_core.bag.reader import open_bag

    print(json.dumps(info_dict(open_bag(a.bag).info()), indent=2) if a.json else bag_info(a.bag))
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

    inputs = []
    for item in a.input:
        if len(item) > 2 or (len(item) == 2 and item[1] != "mcap"):
            p.error(f"--input {' '.join(item)}: takes a URI and optionally the storage id mcap")
        inputs.append(item[0])
    reports = rewrite(inputs, output_bags_from_yaml(a.output_options))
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

    from mts_bringup.experiments.common import fresh_output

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
        print(f"mts bag: unknown command {verb!r} (one of {', '.join(COMMANDS)})", file=sys.stderr)
        return 2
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
    # one answer for every verb: a bad value or a topic the bag lacks is the request's fault
    # (2), a bag that cannot be read or written is the run's (1); as ros2 bag, no traceback
    try:
        return run(p.parse_args(argv[1:]), p)
    except (ValueError, TopicNotInBag) as e:
        print(f"mts bag {verb}: {e}", file=sys.stderr)
        return 2
    except BagError as e:
        print(f"mts bag {verb}: {e}", file=sys.stderr)
        return 1
