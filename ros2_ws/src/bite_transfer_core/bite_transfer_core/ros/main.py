"""The ``main()`` of a node: ``--print-config``, init, spin, a clear exit on a bad parameter,
and shutdown however it ends (house style 4: try/finally with rclpy.try_shutdown)."""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Callable

import rclpy
import rclpy.exceptions
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.task import Future

from bite_transfer_core.realtime import guard_runaway

EXIT_INVALID_PARAMETER = 2


def print_config(text: str) -> None:
    """Write a params-file YAML to stdout and nothing after it: pybullet's import banner waits in
    the C library's stdout buffer until exit, so stdout goes to /dev/null once the YAML is out
    (the output is meant to be redirected into config/<node>.yaml)."""
    sys.stdout.write(text)
    sys.stdout.flush()
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def try_shutdown(context=None) -> None:
    """``rclpy.try_shutdown()`` that tolerates rclpy's own signal handler: on SIGINT its C++ thread
    calls rcl_shutdown without the context's lock, so between try_shutdown's ``ok()`` and its
    ``shutdown()`` the context can already be shut down ("rcl_shutdown already called", a node
    that stopped cleanly would exit 1: a fresh-clone CI run of test_bringup).  Without ``context``,
    the default one is replaced as rclpy does, so that ``rclpy.init()`` works again."""
    try:
        rclpy.try_shutdown(context=context)
    except RCLError:
        if (context if context is not None else rclpy.get_default_context()).ok():
            raise
        if context is None:
            rclpy.try_shutdown()  # shut down already: rclpy drops the default context


def events_executor():
    """rclpy's C++ EventsExecutor (rclpy.experimental, rclpy 7.1.5): about a third less CPU per
    message than the SingleThreadedExecutor here, which on two shared cores is what keeps a 500 Hz
    control loop punctual.  Spin it with :func:`spin` (its ``spin()`` ran no timers here)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def spin(executor, context=None) -> None:
    """Spin ``executor`` until ``context`` (the default one) shuts down."""
    if isinstance(executor, Executor):
        executor.spin()
        return
    context = context if context is not None else rclpy.get_default_context()
    never = Future()
    while context.ok():
        executor.spin_until_future_complete(never, timeout_sec=1.0)


def run_node(make_node: Callable[[], object], node_name: str, config_yaml: Callable[[], str],
             args: list[str] | None = None, make_executor: Callable[[], object] = SingleThreadedExecutor) -> None:
    """Run one node until Ctrl-C or shutdown; ``--print-config`` prints its parameters' YAML.
    An invalid parameter ends the process with exit code 2 and the reason on stderr."""
    argv = sys.argv[1:] if args is None else list(args)
    if argv[:1] == ["--print-config"]:
        print_config(config_yaml())
        return
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ValueError, rclpy.exceptions.InvalidParameterValueException,
                rclpy.exceptions.InvalidParameterTypeException) as exc:
            print(f"{node_name}: invalid parameter: {exc}", file=sys.stderr, flush=True)
            raise SystemExit(EXIT_INVALID_PARAMETER) from None
        # Everything built so far (rclpy, numpy, scipy, the node) is long-lived: out of the
        # collector's reach, a full collection no longer walks it (tens of ms, a stalled loop)
        gc.collect()
        gc.freeze()
        guard_runaway(report=node.get_logger().error)  # a spinning real-time thread: demoted, said
        executor = make_executor()
        executor.add_node(node)
        try:
            spin(executor, node.context)
        except Exception:  # a wait set that fails as Ctrl-C shuts the context down is the shutdown
            if rclpy.ok():
                raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
