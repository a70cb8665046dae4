"""``mts launch sim|rig|replay``: the pip-only stand-in for ``ros2 launch``.

Each node of the graph (config/graph.yaml, the same definition the launch files read) runs in
its own process with the same parameters and remaps, or, composed (launch argument compose;
the default in lockstep), with the other nodes of its container in one process; output lines
are prefixed with the process's name; lifecycle drivers are configured and activated; a
process that dies is restarted when its respawn policy says so. Ctrl-C or SIGTERM stops the
motor first (the stepper driver is deactivated, then stopped), then the other nodes in
reverse start order, and the recorder last so the bag is closed cleanly and holds the
shutdown.
"""

from mts_bringup.runner.cli import build_graph_from_cli, main
from mts_bringup.runner.graph_runner import Runner
from mts_bringup.runner.lifecycle import LifecycleClient
from mts_bringup.runner.process import PARAMETERS_REFUSED, Proc

__all__ = ["PARAMETERS_REFUSED", "LifecycleClient", "Proc", "Runner", "build_graph_from_cli", "main"]
