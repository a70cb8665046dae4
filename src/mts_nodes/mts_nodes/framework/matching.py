"""Whether a node's endpoints have matched their peers, for the lockstep release.

A sample a writer publishes before DDS has matched it with a reader is lost for that reader
(the rig's topics are VOLATILE); once the writer has matched the reader, reliable delivery
recovers what it sent even if the reader matches it later. So a lockstep plant must not take
its first step until every writer of the loop has matched every reader: a graph view (the
endpoints discovery shows) is no evidence of that, since two other participants may not have
matched each other yet. While a node's clock waits for /clock (lockstep, before the plant is
released), its Diagnostics status carries the node's own evidence (:func:`report`): how many
peers each of its publishers and subscriptions has matched (``get_subscription_count``,
``get_publisher_count``: the writer's and reader's matched status) and how many the node's
graph view shows that it can match (:func:`matchable`: same type, compatible QoS). The
runner compares those counts with its own graph view too (a node that has not discovered a
peer yet counts it as neither seen nor matched).

Only the graph's own topics count: those in the node's namespace, and /clock.
/parameter_events, /rosout, /diagnostics are rclpy's or every graph's, and a service is not
a topic (its request and reply endpoints are not listed). A peer the node can never match (a
QoS-incompatible pair, another type) is not waited for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSCompatibility, qos_check_compatible

PUB = "pub"
SUB = "sub"
UNKNOWN = -1  # matched count of an endpoint rclpy holds no object for (see report)
KEY_PREFIX = "matched."  # the status keys: matched.pub./rig/sim/truth = "2/3" (matched/matchable)
STATE_KEY = "matching"  # "all" or "waiting": the node's own verdict (only while it reports)

# (kind, topic) -> (matched, matchable, seen): what the node's endpoints have matched, what
# its graph view shows that they can match, and every peer endpoint it shows
Report = dict[tuple[str, str], tuple[int, int, int]]


# rclpy's own topics and every graph's: no control loop runs through them
NOT_GRAPH = frozenset({"/parameter_events", "/rosout", "/diagnostics"})


def in_graph(topic: str, namespace: str) -> bool:
    """A topic of the graph: in ``namespace`` (e.g. /rig), or /clock."""
    ns = namespace.rstrip("/")
    return topic == "/clock" or (topic.startswith(ns + "/") and topic not in NOT_GRAPH)


def _compatible(pub_qos: Any, sub_qos: Any) -> bool:
    try:
        verdict, _why = qos_check_compatible(pub_qos, sub_qos)
    except Exception:  # a policy value rclpy does not know: let DDS decide, count it
        return True
    return bool(verdict != QoSCompatibility.ERROR)


def matchable(own: Iterable[Any], peers: Iterable[Any], kind: str) -> tuple[int, int]:
    """(matchable, seen): of the ``peers`` (TopicEndpointInfo of the other kind on a topic),
    how many every one of ``own`` (the owner's endpoints of ``kind`` on it, graph infos with
    the QoS DDS offers or requests) can match, and how many there are. With no ``own`` info
    (not discovered yet) every peer counts."""
    own = list(own)
    peers = list(peers)
    if not own:
        return len(peers), len(peers)
    counts = []
    for mine in own:
        n = 0
        for peer in peers:
            if peer.topic_type != mine.topic_type:
                continue
            pub, sub = (mine, peer) if kind == PUB else (peer, mine)
            if _compatible(pub.qos_profile, sub.qos_profile):
                n += 1
        counts.append(n)
    return min(counts), len(peers)


def owned_by(info: Any, name: str, namespace: str) -> bool:
    return bool(info.node_name == name and info.node_namespace.rstrip("/") == namespace.rstrip("/"))


def expected(view: Node, topic: str, kind: str, name: str, namespace: str) -> tuple[int, int]:
    """(matchable, seen) for node ``name``'s endpoints of ``kind`` on ``topic``, as the graph
    view of ``view`` shows them (a node's own, or the runner's)."""
    pubs = view.get_publishers_info_by_topic(topic)
    subs = view.get_subscriptions_info_by_topic(topic)
    mine, theirs = (pubs, subs) if kind == PUB else (subs, pubs)
    own = [i for i in mine if owned_by(i, name, namespace)]
    return matchable(own, theirs, kind)


def report(node: Node) -> Report:
    """The node's matching: for each of its publishers and subscriptions on the graph's
    topics, (matched, matchable, seen). Several endpoints of one kind on one topic: the
    fewest matched. Endpoints the node's graph view shows it owning that rclpy keeps no
    object of (a lifecycle node's transition_event publisher, made by rcl_lifecycle) are
    reported too, matched ``UNKNOWN``: the runner then knows the report covers every
    endpoint the node has, and waits for none of those (no control loop runs through
    them)."""
    name, ns = node.get_name(), node.get_namespace()
    matched: dict[tuple[str, str], int] = {}

    def note(kind: str, topic: str, count: Callable[[], int]) -> None:
        if not in_graph(topic, ns):
            return
        try:
            n = count()
        except Exception:  # destroyed meanwhile
            return
        key = (kind, topic)
        matched[key] = min(n, matched.get(key, n))

    for pub in node.publishers:
        note(PUB, pub.topic_name, pub.get_subscription_count)
    for sub in node.subscriptions:
        note(SUB, sub.topic_name, sub.get_publisher_count)
    for kind, by_node in (
        (PUB, node.get_publisher_names_and_types_by_node),
        (SUB, node.get_subscriber_names_and_types_by_node),
    ):
        try:
            listed = by_node(name, ns)
        except Exception:  # not in its own graph view yet
            listed = []
        for topic, _types in listed:
            if in_graph(topic, ns):
                matched.setdefault((kind, topic), UNKNOWN)
    out: Report = {}
    for (kind, topic), n in matched.items():
        can, seen = expected(node, topic, kind, name, ns)
        out[(kind, topic)] = (n, can, seen)
    return out


def all_matched(rep: Mapping[tuple[str, str], tuple[int, int, int]]) -> bool:
    return all(m >= can or m == UNKNOWN for m, can, _seen in rep.values())


def to_values(rep: Report) -> dict[str, str]:
    """The status values of a report (``matched.<kind>.<topic>`` = "matched/matchable")."""
    values = {STATE_KEY: "all" if all_matched(rep) else "waiting"}
    for (kind, topic), (m, can, _seen) in sorted(rep.items()):
        values[f"{KEY_PREFIX}{kind}.{topic}"] = f"{'?' if m == UNKNOWN else m}/{can}"
    return values


def from_values(values: Mapping[str, str]) -> dict[tuple[str, str], tuple[int, int]] | None:
    """A report read back from status values ((kind, topic) -> (matched, matchable)); None
    when the status carries none (the node does not report: it is not starting)."""
    if STATE_KEY not in values:
        return None
    out: dict[tuple[str, str], tuple[int, int]] = {}
    for key, value in values.items():
        if not key.startswith(KEY_PREFIX):
            continue
        kind, _, topic = key[len(KEY_PREFIX) :].partition(".")
        matched, _, can = value.partition("/")
        try:
            out[(kind, topic)] = (UNKNOWN if matched == "?" else int(matched), int(can))
        except ValueError:
            continue
    return out
