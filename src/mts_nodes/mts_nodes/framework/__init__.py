"""What every mts node shares, a module per job:

* :mod:`.qos`: the topics' QoS profiles;
* :mod:`.params`: validated parameters (declared with a range or check, a bad value refused with
  its reason, the old value kept);
* :mod:`.diagnostics`: one status per node on /diagnostics;
* :mod:`.inputs`: the gate stamped inputs pass, and the stamp <-> seconds (and -> ns) conversion;
* :mod:`.messages`: a message filled from the core dataclass that mirrors it;
* :mod:`.interfaces`: an interface type name to its generated class;
* :mod:`.lifecycle`: the device-node lifecycle base (DeviceNode) and the sensor drivers' (SensorDriver);
* :mod:`.companions`: helper nodes for services that wait and polled subscriptions;
* :mod:`.process`: main(), the executor, the safe stop on SIGINT/SIGTERM, real-time scheduling.

Nodes import what they use from here (``from mts_nodes.framework import Param, run``).
"""

from __future__ import annotations

from mts_nodes.framework.companions import (
    READERS,
    PolledReaders,
    SpunCompanion,
    WaitingServices,
    companion_name,
    companion_node,
)
from mts_nodes.framework.diagnostics import (
    ERROR,
    OK,
    STALE,
    WARN,
    Diagnostics,
)
from mts_nodes.framework.inputs import (
    AHEAD_HORIZON,
    RESYNC_AFTER,
    STAMP_HORIZON,
    InputGate,
    clock_seconds,
    finite,
    ns_to_stamp,
    sec_to_stamp,
    stamp_to_ns,
    stamp_to_sec,
)
from mts_nodes.framework.interfaces import interface_class, split_interface_name
from mts_nodes.framework.lifecycle import (
    DeviceNode,
    SensorDriver,
    answer_invalid_transitions,
    autostart_param,
    close_all,
    open_all,
    poll_rate_param,
)
from mts_nodes.framework.messages import Mirror
from mts_nodes.framework.params import (
    START_ONLY,
    STATE_DIR_ENV,
    Param,
    ParameterError,
    Parameters,
    param_type_name,
    params_of,
    regex_check,
    state_file,
)
from mts_nodes.framework.process import (
    SCHED_ENV,
    AutoStart,
    SafeStop,
    apply_realtime_scheduling,
    default_executor,
    exit_process,
    name_os_thread,
    node_thread,
    run,
    run_nodes,
    uninterruptible,
    wait_until_delivered,
)
from mts_nodes.framework.qos import (
    COMMAND_QOS,
    LATCHED_QOS,
    SAMPLE_QOS,
    STATE_QOS,
    adapted_qos,
)

__all__ = [
    "AutoStart",
    "SafeStop",
    "COMMAND_QOS",
    "Diagnostics",
    "ERROR",
    "InputGate",
    "LATCHED_QOS",
    "Mirror",
    "OK",
    "Param",
    "ParameterError",
    "Parameters",
    "params_of",
    "PolledReaders",
    "READERS",
    "RESYNC_AFTER",
    "SAMPLE_QOS",
    "SCHED_ENV",
    "STATE_DIR_ENV",
    "STALE",
    "AHEAD_HORIZON",
    "STAMP_HORIZON",
    "START_ONLY",
    "STATE_QOS",
    "DeviceNode",
    "SensorDriver",
    "SpunCompanion",
    "WARN",
    "WaitingServices",
    "adapted_qos",
    "answer_invalid_transitions",
    "uninterruptible",
    "state_file",
    "autostart_param",
    "apply_realtime_scheduling",
    "clock_seconds",
    "close_all",
    "companion_name",
    "companion_node",
    "default_executor",
    "exit_process",
    "name_os_thread",
    "node_thread",
    "finite",
    "interface_class",
    "ns_to_stamp",
    "open_all",
    "param_type_name",
    "poll_rate_param",
    "regex_check",
    "run",
    "run_nodes",
    "sec_to_stamp",
    "split_interface_name",
    "stamp_to_ns",
    "stamp_to_sec",
    "wait_until_delivered",
]
