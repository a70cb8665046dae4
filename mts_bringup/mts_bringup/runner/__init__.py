"""The runner behind ``mts launch``, a module per job: ``process`` (one graph process),
``lifecycle`` (transitions asked and checked), ``graph_runner`` (the Runner: start order,
plant release, respawn, ordered stop) and ``launch`` (what ``mts launch`` does: a graph started, run
and stopped; its command line is ``cli/launch.py``)."""

from mts_bringup.runner.graph_runner import Runner
from mts_bringup.runner.launch import build_graph_from_cli
from mts_bringup.runner.lifecycle import LifecycleClient
from mts_bringup.runner.process import PARAMETERS_REFUSED, Proc

__all__ = ["PARAMETERS_REFUSED", "LifecycleClient", "Proc", "Runner", "build_graph_from_cli"]
