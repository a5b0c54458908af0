"""A client of the planner node's ``/plan_bite`` (PlanBite): what ``ros2 service call /plan_bite
bite_transfer_msgs/srv/PlanBite ...`` would do, as two functions.

* :func:`send_request`: one PlanBite request, its response and the round trip;
* :func:`plan_via_service`: a Scene planned by the running node, as a PlanResult (the same
  type the in-process BitePlanner returns).

Both wait with bounded timeouts and raise :class:`ServiceUnavailable`: at most
``min(discovery_timeout, timeout)`` s for the service to appear and ``timeout`` s in all for
the answer ("no planner node answers /plan_bite within N s", or "... went away before
answering" when the node disappears while we wait).  ``bite-transfer plan --service``
(cli/plan.py) is the command line on top of them.
"""

from __future__ import annotations

import os
import time

from bite_transfer_core.ros.main import try_shutdown

DISCOVERY_TIMEOUT = 10.0  # [s] at most this long for the service to appear
GONE_GRACE = 1.0  # [s] the server may be missing this long while we wait for its answer


class ServiceUnavailable(RuntimeError):
    """No server for the service appeared, or none answered, within the timeout."""


def send_request(request, service_name: str = "/plan_bite", timeout: float = 60.0,
                 discovery_timeout: float = DISCOVERY_TIMEOUT):
    """Send one PlanBite request; return (response, round trip [s] from sending to receiving).

    Uses its own rclpy context (initialised and shut down here), so it works whether or not
    the caller has rclpy initialised.  Raises ServiceUnavailable when no server appears within
    min(discovery_timeout, timeout) s or no answer arrives within ``timeout`` s.
    """
    import rclpy
    from bite_transfer_msgs.srv import PlanBite
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        node = rclpy.create_node(f"bite_transfer_cli_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            client = node.create_client(PlanBite, service_name)
            t_start = time.monotonic()
            wait = min(discovery_timeout, timeout)
            if not client.wait_for_service(timeout_sec=wait):
                raise ServiceUnavailable(f"no planner node answers {service_name} within {wait:g} s "
                                         "(start one: bite-transfer run bite_transfer_planner planner)")
            t0 = time.perf_counter()
            future = client.call_async(request)
            deadline = t_start + timeout
            gone_since = None
            while not future.done():
                now = time.monotonic()
                if now >= deadline:
                    client.remove_pending_request(future)
                    raise ServiceUnavailable(f"no planner node answers {service_name} within {timeout:g} s "
                                             "(the service exists but sent no answer)")
                executor.spin_until_future_complete(future, timeout_sec=min(0.25, deadline - now))
                if future.done():
                    break
                if client.service_is_ready():
                    gone_since = None
                elif gone_since is None:
                    gone_since = time.monotonic()
                elif time.monotonic() - gone_since > GONE_GRACE:
                    client.remove_pending_request(future)
                    raise ServiceUnavailable(f"the planner node serving {service_name} went away before "
                                             "answering")
            t1 = time.perf_counter()
            return future.result(), t1 - t0
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    finally:
        try_shutdown(context)


def plan_via_service(scene, method: str = "", seed: int = 0, weights=None, plan_timeout: float = 0.0,
                     service_name: str = "/plan_bite", timeout: float = 60.0,
                     discovery_timeout: float = DISCOVERY_TIMEOUT):
    """Ask the running planner node to plan ``scene`` (its food mesh, p_f, mouth and mouth pose).

    ``method`` "" and ``plan_timeout`` 0 [s] are the node's defaults; ``weights`` a Weights or
    None (the node's).  The node's parameters (N, K, budgets, ...) apply.  Returns a PlanResult
    whose timings are the node's sampling, clustering and planning plus ``round_trip`` [s];
    its plans' ``path_cost`` is not in the message.  Raises ServiceUnavailable (see send_request).
    """
    from bite_transfer_planner.ros.conversions import response_to_result
    from bite_transfer_planner.ros.request import request_from_scene

    request = request_from_scene(scene, method=method or "", seed=seed, timeout=plan_timeout, weights=weights)
    response, round_trip = send_request(request, service_name, timeout, discovery_timeout)
    result = response_to_result(response)
    result.timings["round_trip"] = round_trip
    return result


if __name__ == "__main__":
    raise SystemExit("the command line moved: bite-transfer plan --service ... "
                     "(or python -m bite_transfer_planner.cli.plan --service ...)")
