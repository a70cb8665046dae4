"""The runner's lifecycle client: a transition asked of a node, and its state read back,
robust to a node still starting and to a request lost after a respawn."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from mts_bringup.graph.model import NodeSpec
from mts_bringup.runner.process import Proc

PARAMETERS_REFUSED = 2  # a node's exit status when it refuses its parameters at start-up
TRANSITION_CONFIGURE = 1
TRANSITION_ACTIVATE = 3
TRANSITION_DEACTIVATE = 4
# lifecycle_msgs/State ids each transition ends in
GOAL_STATE = {TRANSITION_CONFIGURE: 2, TRANSITION_ACTIVATE: 3, TRANSITION_DEACTIVATE: 2}
TRANSITION_STATES = (
    10  # lifecycle_msgs/State ids >= 10: configuring, cleaningup, shuttingdown, activating, ...
)


class LifecycleClient:
    """Service calls from the runner's node, spinning it (``spin_once``) while it waits."""

    def __init__(self, node: Any, spin_once: Callable[[float], None]) -> None:
        self.node = node
        self.spin_once = spin_once

    def call(self, srv_type: Any, name: str, request: Any, timeout: float, proc: Proc) -> Any:
        """One service call with a fresh client; None when nothing answered in time."""
        client = self.node.create_client(srv_type, name)
        try:
            end = time.monotonic() + timeout
            while not client.wait_for_service(timeout_sec=0.05):
                if time.monotonic() > end or not proc.alive():
                    return None
            future = client.call_async(request)
            while not future.done():
                if time.monotonic() > end or not proc.alive():
                    return None
                self.spin_once(0.02)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def change_state(self, proc: Proc, node: NodeSpec, transition: int, timeout: float) -> bool:
        """Ask a lifecycle node for a transition. A request nobody answers is not simply sent
        again (a node that is still starting holds it and would then get it twice): the
        runner asks for the node's state instead. The goal state means done; the old state,
        from a node that answers, means the request was lost (after a respawn the dead
        process's service stays discovered until its lease expires, and a request sent
        before the new server is matched goes nowhere), and only then is it sent again."""
        from lifecycle_msgs.srv import ChangeState, GetState

        end = time.monotonic() + timeout
        req = ChangeState.Request()
        req.transition.id = transition
        change, get = f"{node.fqn}/change_state", f"{node.fqn}/get_state"

        def state_now() -> int | None:
            st = self.call(GetState, get, GetState.Request(), min(2.0, end - time.monotonic()), proc)
            return None if st is None else int(st.current_state.id)

        while time.monotonic() < end and proc.alive():
            result = self.call(ChangeState, change, req, min(2.0, end - time.monotonic()), proc)
            if result is not None:
                # refused: a request answered late (its reply lost) may already have done it
                return bool(result.success) or state_now() == GOAL_STATE[transition]
            while time.monotonic() < end and proc.alive():
                state = state_now()
                if state is None:
                    continue  # not spinning yet: our request waits in it
                if state == GOAL_STATE[transition]:
                    return True
                if state >= TRANSITION_STATES:
                    time.sleep(0.05)  # configuring/activating...: our request is being carried out
                    continue
                break  # it answers, and never saw our request: send it again
        return False
