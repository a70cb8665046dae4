"""ros2cli's ``--qos-*`` options and the profile they describe."""

from __future__ import annotations

import argparse
from typing import Any


def _policies() -> list[tuple[str, Any, str]]:
    """The settings given by a short key, in the order of the help: (setting, its rclpy policy
    enum, a note for its help). ``--qos-SETTING`` takes the enum's short keys and sets
    ``profile.SETTING``; reliability and durability, when not given, follow what the
    publishers offer (:func:`subscription_profile`)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSLivelinessPolicy, QoSReliabilityPolicy

    offered = "; default: what the running endpoints offer"
    return [
        ("history", QoSHistoryPolicy, ""),
        ("reliability", QoSReliabilityPolicy, offered),
        ("durability", QoSDurabilityPolicy, offered),
        ("liveliness", QoSLivelinessPolicy, ""),
    ]


def add_qos_arguments(p: argparse.ArgumentParser, verb: str, default_profile: str) -> None:
    """ros2topic's add_qos_arguments: a preset, and one option per setting that overrides it."""
    from rclpy.qos import QoSPresetProfiles

    p.add_argument(
        "--qos-profile",
        choices=QoSPresetProfiles.short_keys(),
        default=default_profile,
        help=f"quality of service preset profile to {verb} with (default: {default_profile})",
    )
    p.add_argument(
        "--qos-depth", metavar="N", type=int, help=f"queue size to {verb} with (overrides the profile)"
    )
    for name, policy, note in _policies():
        p.add_argument(
            f"--qos-{name}", choices=policy.short_keys(), help=f"{name} (overrides the profile{note})"
        )
    p.add_argument(
        "--qos-liveliness-lease-duration-seconds",
        type=float,
        metavar="S",
        help="s, liveliness lease duration (overrides the profile)",
    )


def qos_overridden(args: Any) -> bool:
    """Whether a setting was given: then a subscription takes exactly what was asked for, not
    what the publishers offer."""
    keys = ["qos_depth", "qos_liveliness_lease_duration_seconds", *(f"qos_{n}" for n, _, _ in _policies())]
    return any(getattr(args, k) is not None for k in keys)


def profile_from_args(args: Any) -> Any:
    """The preset named by --qos-profile with every --qos-* override applied."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles

    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    for name, policy, _ in _policies():
        key = getattr(args, f"qos_{name}")
        if key:
            setattr(profile, name, policy.get_from_short_key(key))
    lease = args.qos_liveliness_lease_duration_seconds
    if lease is not None and lease >= 0:
        profile.liveliness_lease_duration = Duration(nanoseconds=int(lease * 1e9))
    if args.qos_depth is not None and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def subscription_profile(node: Any, topic: str, args: Any) -> tuple[Any, list[str]]:
    """The profile to subscribe with, and notes to print: the overrides when given, else the
    preset made compatible with every publisher (reliable / transient-local only when all of
    them offer it)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles, QoSReliabilityPolicy

    if qos_overridden(args):
        return profile_from_args(args), []
    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    pubs = node.get_publishers_info_by_topic(topic)
    if not pubs:
        return profile, []
    notes = []
    # what every publisher offers (reliable, transient local), else what connects to all of
    # them, saying so as ros2cli does
    for setting, policy, offered, fallback in (
        ("reliability", QoSReliabilityPolicy, "RELIABLE", "BEST_EFFORT"),
        ("durability", QoSDurabilityPolicy, "TRANSIENT_LOCAL", "VOLATILE"),
    ):
        offering = sum(1 for i in pubs if getattr(i.qos_profile, setting) == policy[offered])
        if 0 < offering < len(pubs):
            label = f"QoS{setting.capitalize()}Policy"
            notes.append(
                f"Some, but not all, publishers are offering {label}.{offered}. Falling back "
                f"to {label}.{fallback} as it will connect to all publishers"
            )
        setattr(profile, setting, policy[offered if offering == len(pubs) else fallback])
    return profile, notes
