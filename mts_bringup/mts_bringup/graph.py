"""The rig's graph, defined once in ``config/graph.yaml`` and resolved here.

Both worlds build their processes from :func:`load_graph`: the launch files for a full ROS 2
install (``ros2 launch mts_bringup sim.launch.py``) and the pip-only runner
(``mts launch sim``). Same nodes, same parameters, same remaps, same namespace.
"""

from __future__ import annotations

import math
import os
import re
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ARG_RE = re.compile(r"\$\((\w+)\)")
MAX_YAML_DEPTH = 64  # nesting levels a graph or parameter file may have (ROS parameter files: a few)
MAX_YAML_BYTES = 16 * 1024 * 1024  # a graph or parameter file is kilobytes; more is not one


class GraphError(ValueError):
    """A graph or parameter file is malformed; the message names the file and the line."""


@dataclass
class NodeSpec:
    """One process of the graph."""

    name: str
    package: str
    executable: str
    namespace: str
    parameters: dict[str, Any] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    lifecycle: bool = False
    respawn: bool = False
    respawn_delay: float = 1.0
    motor: bool = False
    recorder: bool = False
    sched_priority: int = 0  # SCHED_FIFO priority when the graph runs in real time (0: none)

    @property
    def fqn(self) -> str:
        return f"/{self.namespace}/{self.name}" if self.namespace else f"/{self.name}"

    def ros_args(self, params_file: str | None = None) -> list[str]:
        """The ``--ros-args`` a process needs: namespace, node name, remaps, parameters."""
        args = ["--ros-args", "-r", f"__ns:=/{self.namespace}", "-r", f"__node:={self.name}"]
        for src, dst in self.remaps.items():
            args += ["-r", f"{src}:={dst}"]
        if params_file:
            args += ["--params-file", params_file]
        else:
            for k, v in self.parameters.items():
                args += ["-p", f"{k}:={format_value(v)}"]
        return args


CONTAINER_EXECUTABLE = "container"


def params_file_text(sections: Mapping[str, Mapping[str, Any]]) -> str:
    """A ROS 2 parameter file: node (fully qualified) -> its parameters."""
    return yaml.safe_dump({fqn: {"ros__parameters": dict(p)} for fqn, p in sections.items()}, sort_keys=True)


@dataclass
class ProcessSpec:
    """One process of the graph: a single node, or a container hosting several (ROS 2
    composition: one executor, and Fast DDS delivers between its nodes in-process, with no
    transport and no thread hand-off)."""

    name: str
    package: str
    executable: str
    namespace: str
    nodes: list[NodeSpec]
    container: bool = False
    sched_priority: int = 0  # SCHED_FIFO priority the process asks for (0: the normal scheduler)

    @property
    def lifecycle_nodes(self) -> list[NodeSpec]:
        return [n for n in self.nodes if n.lifecycle]

    @property
    def motor_nodes(self) -> list[NodeSpec]:
        return [n for n in self.nodes if n.motor]

    @property
    def respawn(self) -> bool:
        # restarting a container restarts all its nodes: only when each of them allows it
        return all(n.respawn for n in self.nodes)

    @property
    def respawn_delay(self) -> float:
        return max(n.respawn_delay for n in self.nodes)

    @property
    def motor(self) -> bool:
        return bool(self.motor_nodes)

    @property
    def recorder(self) -> bool:
        return any(n.recorder for n in self.nodes)

    @property
    def holds_plant(self) -> bool:
        """A node waits for the runner's sim/start (lockstep ``start_on_request``)."""
        return any(n.parameters.get("start_on_request") is True for n in self.nodes)

    def environment(self) -> dict[str, str]:
        """Environment variables the process needs (its real-time scheduling)."""
        return {"MTS_SCHED_FIFO": str(self.sched_priority)} if self.sched_priority else {}

    def params_yaml(self) -> str:
        """The process's parameters as one ROS 2 parameter file, a section per node."""
        return params_file_text({n.fqn: n.parameters for n in self.nodes})

    def executable_args(self) -> list[str]:
        """Arguments before ``--ros-args``: a container's nodes, by executable name."""
        return [n.executable for n in self.nodes] if self.container else []

    def ros_args(self, params_file: str | None = None) -> list[str]:
        """The ``--ros-args`` of the process. A container's remaps are node-specific
        (``node:from:=to``), and its nodes keep their own names (no ``__node`` rule, which
        would rename every node of the process)."""
        if not self.container:
            return self.nodes[0].ros_args(params_file)
        args = ["--ros-args", "-r", f"__ns:=/{self.namespace}"]
        for n in self.nodes:
            for src, dst in n.remaps.items():
                args += ["-r", f"{n.name}:{src}:={dst}"]
        if params_file:
            args += ["--params-file", params_file]
        else:
            for n in self.nodes:
                for k, v in n.parameters.items():
                    args += ["-p", f"{n.name}:{k}:={format_value(v)}"]
        return args


@dataclass
class Graph:
    profile: str
    namespace: str
    arguments: dict[str, str]
    nodes: list[NodeSpec]
    processes: list[ProcessSpec] = field(default_factory=list)

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(
            f"no node {name!r} in the {self.profile} graph ({', '.join(n.name for n in self.nodes)})"
        )


def format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)


def default_graph_file() -> Path:
    """config/graph.yaml: from the source tree when importable from it, else the install."""
    here = Path(__file__).resolve().parents[1] / "config" / "graph.yaml"
    if here.is_file():
        return here
    from mts_bringup.ament import package_share

    return package_share("mts_bringup") / "config" / "graph.yaml"


def config_dir() -> Path:
    """mts_bringup's config/ directory (graph.yaml, line_lut.csv, the Foxglove layout).

    Two steps, on purpose: config/ lies beside the Python package, not in it (setup.py installs
    it as data_files to share/mts_bringup/config), so importlib.resources (mts_core.data's
    lookup) cannot see it, and the source tree comes before the ament share so that a
    symlink install or a checkout reads the files as edited, a config file added since the
    last colcon build included."""
    return default_graph_file().parent


def _is_workspace(path: Path) -> bool:
    return (path / "mts").is_file() and (path / "mts_bringup" / "setup.py").is_file()


def workspace_root() -> Path | None:
    """The mts workspace, the checkout holding ``./mts`` (tests/, benchmarks/, .cache/):
    MTS_WORKSPACE, which ``./mts`` sets; else the checkout this package is imported from (a
    source or symlink install); else the nearest parent of the working directory that is one.
    None outside any workspace (a copied install run from elsewhere)."""
    env = os.environ.get("MTS_WORKSPACE")
    if env:
        return Path(env)
    try:
        cwd = Path.cwd().resolve()
    except OSError:  # the working directory was removed
        cwd = None
    candidates = [Path(__file__).resolve().parents[2]]
    if cwd is not None:
        candidates += [cwd, *cwd.parents]
    return next((p for p in candidates if _is_workspace(p)), None)


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a directory"))  # fmt: skip
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_text_file(path: Path) -> str:
    """A configuration file's text: a regular file of UTF-8 text at most MAX_YAML_BYTES long.
    A FIFO or a device (``/dev/zero``) is refused before it is opened, so reading never
    blocks or runs on; binary content is refused naming the line and byte."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise GraphError(f"{path}: cannot read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise GraphError(f"{path}: {_file_kind(st.st_mode)}, not a regular file: give a YAML file on disk")
    if st.st_size > MAX_YAML_BYTES:
        raise GraphError(
            f"{path}: {st.st_size} bytes, more than the {MAX_YAML_BYTES} a YAML file here may have"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise GraphError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise GraphError(
            f"{path}:{line}: not UTF-8 text (a binary file?): byte 0x{data[e.start]:02x} at offset {e.start}"
        ) from None


def _check_depth(path: Path, text: str) -> None:
    """Refuse YAML nested deeper than MAX_YAML_DEPTH, naming the line, before it is built:
    PyYAML builds nested collections recursively (5000 levels: RecursionError), while its
    parser, which this walks, does not recurse."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark is not None else 1
                raise GraphError(f"{path}:{line}: nested deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def read_yaml(path: Path) -> Any:
    """YAML from a file; a file that cannot be read is named, a syntax error with its line,
    a FIFO, device, binary or too deeply nested file with the reason (read_text_file)."""
    text = read_text_file(path)
    try:
        _check_depth(path, text)
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e)
        raise GraphError(f"{path}{line}: malformed YAML: {problem}") from None


def parse_scalar(text: str) -> Any:
    """A command-line value as ROS would type it: true/false, int, float, list, else string."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None:
        return ""
    return value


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


def _line_of(path: Path, key: str) -> str:
    try:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(rf"\s*{re.escape(key)}\s*:", line):
                return f"{path}:{i}"
    except OSError:
        pass
    return str(path)


def _substitute(value: Any, args: Mapping[str, str], path: Path, where: str) -> Any:
    if isinstance(value, str):
        m = ARG_RE.fullmatch(value.strip())
        if m:
            name = m.group(1)
            if name not in args:
                raise GraphError(f"{_line_of(path, where)}: unknown launch argument $({name}) in {where}")
            return parse_scalar(args[name])
        return ARG_RE.sub(lambda mm: str(args[mm.group(1)]), value)
    if isinstance(value, list):
        return [_substitute(v, args, path, where) for v in value]
    if isinstance(value, dict):
        return {k: _substitute(v, args, path, where) for k, v in value.items()}
    return value


def check_node_parameters(graph: Graph) -> None:
    """Check every node's parameters against what the node itself declares (its module's
    ``PARAMS``: type, range, choices, checks), so that a launch argument or ``-p`` value the
    node would refuse stops the launch before anything starts, ``--dry-run`` included (a
    ``controller:=bogus`` used to pass it). GraphError listing each refusal."""
    import importlib

    problems: list[str] = []
    for spec in graph.nodes:
        try:
            module = importlib.import_module(f"{spec.package}.{spec.executable}")
        except ImportError:
            continue  # not one of ours: the node checks its own parameters when it starts
        declared = {p.name: p for p in getattr(module, "PARAMS", [])}
        for name, value in spec.parameters.items():
            p = declared.get(name)
            if p is None:
                continue  # a ROS parameter (use_sim_time) or one the node declares itself
            reason = _param_type_reason(name, p.default, value) or p.validate(value)
            if reason is not None:
                problems.append(f"{spec.name}: {reason}")
    if problems:
        raise GraphError("parameters the nodes would refuse:\n  " + "\n  ".join(problems))


def _param_type_reason(name: str, default: Any, value: Any) -> str | None:
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:
        return None
    return None if ok else f"{name} = {value!r} is not a {type(default).__name__}"


def argument_defaults(path: Path | None = None) -> dict[str, tuple[str, str]]:
    """name -> (default, description) of the graph's launch arguments."""
    path = path or default_graph_file()
    doc = read_yaml(path)
    return {
        k: (str(v.get("default", "")), str(v.get("description", ""))) for k, v in doc["arguments"].items()
    }


def read_params_file(path: Path) -> dict[str, dict[str, Any]]:
    """A ROS 2 parameter file -> node name -> parameters. Node keys may be ``name``,
    ``/ns/name``, ``ns/name`` or the wildcard ``/**``."""
    doc = read_yaml(path)
    if not isinstance(doc, dict):
        raise GraphError(f"{path}:1: a parameter file maps node names to {{ros__parameters: ...}}")
    out: dict[str, dict[str, Any]] = {}
    for key, body in doc.items():
        if (
            not isinstance(body, dict)
            or "ros__parameters" not in body
            or not isinstance(body["ros__parameters"], dict)
        ):
            raise GraphError(f"{_line_of(path, str(key))}: {key!r} has no ros__parameters mapping")
        name = "**" if str(key).strip("/") in ("**", "*") else str(key).strip("/").split("/")[-1]
        out.setdefault(name, {}).update(body["ros__parameters"])
    return out


def parse_param_override(text: str) -> tuple[str, str, Any]:
    """``node.param:=value`` (or ``node.param=value``) -> (node, param, typed value)."""
    m = re.fullmatch(r"([A-Za-z_]\w*)\.([A-Za-z_][\w.]*)\s*:?=(.*)", text)
    if not m:
        raise GraphError(f"parameter override {text!r}: expected NODE.PARAM:=VALUE")
    return m.group(1), m.group(2), parse_scalar(m.group(3))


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
                f"{_line_of(path, 'profiles')}: profile {profile} names node {name!r}, not defined under nodes"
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
        raise GraphError(f"{_line_of(path, node)}: node {node}: sched_priority {value!r}: 0 (none) or 1-99")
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
        raise GraphError(f"{_line_of(path, key)}: {key} maps a name to a list of nodes")
    member: dict[str, str] = {}
    for cname, names in containers.items():
        if not isinstance(names, list):
            raise GraphError(f"{_line_of(path, str(cname))}: container {cname} needs a list of node names")
        for n in names:
            if n not in doc["nodes"]:
                raise GraphError(
                    f"{_line_of(path, str(cname))}: container {cname} names node {n!r}, not defined under nodes"
                )
            if n in member:
                raise GraphError(
                    f"{_line_of(path, str(cname))}: node {n!r} is in two containers ({member[n]}, {cname})"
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
                f"{_line_of(path, n.name)}: node {n.name} runs executable {n.executable}: a container "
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
