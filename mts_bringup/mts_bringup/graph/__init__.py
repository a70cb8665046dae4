"""The rig's graph, defined once in ``config/graph.yaml`` and resolved here.

Both worlds build their processes from :func:`load_graph`: the launch files for a full ROS 2
install (``ros2 launch mts_bringup sim.launch.py``) and the pip-only runner
(``mts launch sim``). Same nodes, same parameters, same remaps, same namespace.

The package, by job: :mod:`.model` (nodes, processes, the graph, GraphError), :mod:`.files`
(config/, the workspace, reading a configuration file), :mod:`.params` (parameter files and
overrides, the nodes' declared parameters); this module resolves graph.yaml with its launch
arguments into a :class:`~mts_bringup.graph.model.Graph`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mts_bringup.graph.files import default_graph_file, line_of, read_yaml
from mts_bringup.graph.model import CONTAINER_EXECUTABLE, Graph, GraphError, NodeSpec, ProcessSpec
from mts_bringup.graph.params import declared_params, parse_scalar

ARG_RE = re.compile(r"\$\((\w+)\)")


def _typed_like(name: str, value: str, default: str) -> str:
    """A launch argument checked against its default's type: a number where the default is
    a float (``normal_force:=1`` is 1.0, not the integer a node declared as double refuses),
    an integer where it is one, true/false where it is a flag; refused naming the argument."""
    want = parse_scalar(default)
    if isinstance(want, bool):
        got = parse_scalar(value)
        if not isinstance(got, bool):
            raise GraphError(f"launch argument {name}={value!r}: true or false")
        return "true" if got else "false"
    if isinstance(want, float):
        got = parse_scalar(value)
        if isinstance(got, bool) or not isinstance(got, int | float) or not math.isfinite(got):
            raise GraphError(f"launch argument {name}={value!r}: a finite number (like {default})")
        return repr(float(got))
    if isinstance(want, int):
        got = parse_scalar(value)
        if isinstance(got, bool) or not isinstance(got, int):
            raise GraphError(f"launch argument {name}={value!r}: an integer (like {default})")
        return str(got)
    return value


def _substitute(value: Any, args: Mapping[str, str], path: Path, where: str) -> Any:
    if isinstance(value, str):
        m = ARG_RE.fullmatch(value.strip())
        if m:
            name = m.group(1)
            if name not in args:
                raise GraphError(f"{line_of(path, where)}: unknown launch argument $({name}) in {where}")
            return parse_scalar(args[name])
        return ARG_RE.sub(lambda mm: str(args[mm.group(1)]), value)
    if isinstance(value, list):
        return [_substitute(v, args, path, where) for v in value]
    if isinstance(value, dict):
        return {k: _substitute(v, args, path, where) for k, v in value.items()}
    return value


def argument_defaults(path: Path | None = None) -> dict[str, tuple[str, str]]:
    """name -> (default, description) of the graph's launch arguments."""
    path = path or default_graph_file()
    doc = read_yaml(path)
    return {
        k: (str(v.get("default", "")), str(v.get("description", ""))) for k, v in doc["arguments"].items()
    }


def load_graph(
    profile: str,
    arguments: Mapping[str, str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    path: Path | None = None,
) -> Graph:
    """Resolve a profile (sim | rig | replay) into its processes.

    ``arguments``: launch arguments (strings, as typed). ``overrides``: node name (or
    ``**`` for every node) -> parameters, applied last (from parameter files and -p).
    """
    path = path or default_graph_file()
    doc = read_yaml(path)
    if not isinstance(doc, dict) or "profiles" not in doc or "nodes" not in doc:
        raise GraphError(f"{path}:1: a graph file needs 'profiles' and 'nodes'")
    profiles = doc["profiles"]
    if profile not in profiles:
        raise GraphError(f"unknown profile {profile!r}: {path} defines {', '.join(profiles)}")
    defaults = {k: str(v.get("default", "")) for k, v in doc.get("arguments", {}).items()}
    args = dict(defaults)
    for k, v in (arguments or {}).items():
        if k not in defaults:
            raise GraphError(f"unknown launch argument {k!r} (known: {', '.join(sorted(defaults))})")
        args[k] = _typed_like(k, str(v), defaults[k])
    if profile == "rig":
        args.setdefault("backend", "hw")
        if (arguments or {}).get("backend") is None:
            args["backend"] = "hw"
    backend = args.get("backend", "sim")
    backends = doc.get("backends", {})
    if backend not in backends:
        raise GraphError(f"launch argument backend={backend!r}: one of {', '.join(backends)}")
    if profile == "rig" and backend == "sim":
        raise GraphError("the rig profile has no simulated plant: use backend=hw (or the sim profile)")
    if args.get("plant_file"):
        _plant_file_argument(args, "profile" in (arguments or {}))
    plant_profile = args.get("profile", "ideal")
    plant_profiles = doc.get("plant_profiles") or {"ideal": {}}
    if plant_profile not in plant_profiles:
        raise GraphError(f"launch argument profile={plant_profile!r}: one of {', '.join(plant_profiles)}")
    plant_settings = {str(k): dict(v or {}) for k, v in (plant_profiles[plant_profile] or {}).items()}
    for arg_name, targets in (doc.get("argument_parameters") or {}).items():
        if str(args.get(arg_name, "")).strip():
            for node_name, param in dict(targets).items():
                plant_settings.setdefault(str(node_name), {})[str(param)] = str(args[arg_name]).strip()
    lockstep = parse_scalar(args.get("lockstep", "false")) is True
    use_sim_time = lockstep or parse_scalar(args.get("use_sim_time", "false")) is True
    if use_sim_time and not lockstep and profile in ("sim", "rig"):
        # nothing in these graphs publishes /clock outside lockstep: every stamp would be 0,
        # the watchdogs' node clock would stand still and only the drive's 1 s wall-clock
        # backstop would stop a motor whose commander died (measured: 1075 ms)
        raise GraphError(
            f"use_sim_time=true without lockstep: the {profile} graph has no clock source (the "
            "simulated plant publishes /clock only in lockstep), so every stamp would be 0 and the "
            "watchdogs would wait on a clock that never moves; use lockstep:=true on the simulated "
            "plant, or leave use_sim_time false"
        )
    names = list(profiles[profile])
    if lockstep:
        names = [n for n in names if n not in (doc.get("not_in_lockstep") or [])]
    for arg_name, node_name in (doc.get("optional") or {}).items():
        if parse_scalar(args.get(arg_name, "false")) is True and node_name not in names:
            names.append(node_name)
    namespace = str(doc.get("namespace", "rig"))
    nodes: list[NodeSpec] = []
    for name in names:
        body = doc["nodes"].get(name)
        if body is None:
            raise GraphError(
                f"{line_of(path, 'profiles')}: profile {profile} names node {name!r}, not defined under nodes"
            )
        subst = dict(args, config_dir=str(path.parent))
        params = _substitute(dict(body.get("parameters") or {}), subst, path, name)
        if name in backends[backend]:
            params["backend"] = backends[backend][name]
        params.update(plant_settings.get(name, {}))
        params["use_sim_time"] = use_sim_time
        for key in ("**", name):
            params.update(dict((overrides or {}).get(key, {})))
        nodes.append(
            NodeSpec(
                name=name,
                package=str(body.get("package", "mts_nodes")),
                executable=str(body.get("executable", name)),
                namespace=namespace,
                parameters=params,
                remaps={str(k): str(v) for k, v in (body.get("remaps") or {}).items()},
                lifecycle=bool(body.get("lifecycle", False)),
                respawn=bool(body.get("respawn", False)),
                respawn_delay=float(body.get("respawn_delay", 1.0)),
                motor=bool(body.get("motor", False)),
                recorder=bool(body.get("recorder", False)),
                sched_priority=_priority(body.get("sched_priority", 0), path, name),
            )
        )
    _estimator_defaults(doc, path, nodes)
    key = "lockstep_containers" if lockstep and "lockstep_containers" in doc else "containers"
    processes = _compose(doc, path, nodes, namespace, _compose_choice(args, lockstep), key)
    # auto: on the rig, whose loop must hold its deadlines; a simulation on a desk keeps the
    # normal scheduler unless asked (realtime:=true), so it does not starve other work. In
    # lockstep (never the loop: it runs flat out) the recorder still gets its priority unless
    # realtime:=false: it must keep up with a graph running as fast as the machine allows,
    # and its work is bounded by the message rate
    realtime = _flag_choice(args, "realtime", lockstep=lockstep, auto=profile == "rig")
    recorder_only = lockstep and str(args.get("realtime", "auto")).strip().lower() == "auto"
    for proc in processes:
        if realtime or (recorder_only and proc.recorder):
            proc.sched_priority = max(n.sched_priority for n in proc.nodes)
    return Graph(profile=profile, namespace=namespace, arguments=args, nodes=nodes, processes=processes)


def _estimator_defaults(doc: dict[str, Any], path: Path, nodes: list[NodeSpec]) -> None:
    """graph.yaml's ``estimator_defaults`` (controller node -> estimator node): the controller
    takes the settings whose defaults depend on the estimate it reads
    (mts_core.control.config.estimator_defaults) for the method its estimator resolved to (a
    profile's, the estimator argument's, -p's or a parameter file's, else the node's declared
    default), under every parameter it was given itself, which wins."""
    from mts_core.control.config import estimator_defaults

    wiring = doc.get("estimator_defaults") or {}
    if not isinstance(wiring, dict):
        raise GraphError(
            f"{line_of(path, 'estimator_defaults')}: estimator_defaults maps a controller node to its estimator node"
        )
    by_name = {n.name: n for n in nodes}
    for ctl_name, est_name in wiring.items():
        for name in (ctl_name, est_name):
            if name not in doc["nodes"]:
                raise GraphError(
                    f"{line_of(path, 'estimator_defaults')}: estimator_defaults names node {name!r}, not defined under nodes"
                )
        ctl, est = by_name.get(str(ctl_name)), by_name.get(str(est_name))
        if ctl is None or est is None:
            continue
        declared = declared_params(est).get("method")
        method = est.parameters.get("method", declared.default if declared is not None else "")
        ctl.parameters = {**estimator_defaults(str(method)), **ctl.parameters}


def _plant_file_argument(args: dict[str, str], profile_given: bool) -> None:
    """Launch argument plant_file: checked here, before any process starts (a bad file is
    refused naming its line), made absolute (the nodes need not share this directory), and,
    unless profile was given too, the file's own profile is the graph's (a fitted test-bed
    twin says ``profile: testbed``; a file without one is ideal, as the loader reads it)."""
    from mts_core.plant import load_plant_config

    path = Path(args["plant_file"]).expanduser().absolute()
    try:
        cfg = load_plant_config(path)
    except ValueError as e:
        raise GraphError(f"launch argument plant_file: {e}") from None
    args["plant_file"] = str(path)
    if not profile_given:
        args["profile"] = cfg.profile


def _priority(value: Any, path: Path, node: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 99:
        raise GraphError(f"{line_of(path, node)}: node {node}: sched_priority {value!r}: 0 (none) or 1-99")
    return value


def _flag_choice(args: Mapping[str, str], name: str, lockstep: bool, auto: bool) -> bool:
    """A launch argument that is auto, true or false; ``auto`` is what auto means here."""
    value = str(args.get(name, "auto")).strip().lower()
    if value == "auto":
        return auto
    parsed = parse_scalar(value)
    if parsed is True or parsed is False:
        if name == "realtime" and parsed and lockstep:
            raise GraphError("launch argument realtime=true: not with lockstep (it runs flat out)")
        return parsed
    raise GraphError(f"launch argument {name}={value!r}: one of auto, true, false")


def _compose_choice(args: Mapping[str, str], lockstep: bool) -> bool:
    return _flag_choice(args, "compose", lockstep=lockstep, auto=lockstep)


def _compose(
    doc: dict[str, Any],
    path: Path,
    nodes: list[NodeSpec],
    namespace: str,
    compose: bool,
    key: str = "containers",
) -> list[ProcessSpec]:
    """Processes, in start order: a node's own, or (composing) its container's (from
    ``doc[key]``), placed where the container's first node of this profile stands."""
    containers = doc.get(key) or {}
    if not isinstance(containers, dict):
        raise GraphError(f"{line_of(path, key)}: {key} maps a name to a list of nodes")
    member: dict[str, str] = {}
    for cname, names in containers.items():
        if not isinstance(names, list):
            raise GraphError(f"{line_of(path, str(cname))}: container {cname} needs a list of node names")
        for n in names:
            if n not in doc["nodes"]:
                raise GraphError(
                    f"{line_of(path, str(cname))}: container {cname} names node {n!r}, not defined under nodes"
                )
            if n in member:
                raise GraphError(
                    f"{line_of(path, str(cname))}: node {n!r} is in two containers ({member[n]}, {cname})"
                )
            member[str(n)] = str(cname)
    order = {str(n): i for names in containers.values() for i, n in enumerate(names)}
    out: list[ProcessSpec] = []
    placed: dict[str, ProcessSpec] = {}
    for n in nodes:
        cname = member.get(n.name) if compose else None
        if cname is None:
            out.append(ProcessSpec(n.name, n.package, n.executable, namespace, [n]))
            continue
        if n.executable != n.name:
            raise GraphError(
                f"{line_of(path, n.name)}: node {n.name} runs executable {n.executable}: a container "
                "hosts nodes under their executables' own names"
            )
        if cname not in placed:
            placed[cname] = ProcessSpec(cname, n.package, CONTAINER_EXECUTABLE, namespace, [], container=True)
            out.append(placed[cname])
        placed[cname].nodes.append(n)
    # a container creates its nodes in the order of its list
    for p in placed.values():
        p.nodes.sort(key=lambda n: order[n.name])
    # a container left with one node is that node's own process
    return [
        ProcessSpec(p.nodes[0].name, p.nodes[0].package, p.nodes[0].executable, namespace, p.nodes)
        if p.container and len(p.nodes) == 1
        else p
        for p in out
    ]
