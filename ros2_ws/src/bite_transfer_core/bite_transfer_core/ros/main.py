"""The ``main()`` of a node: ``--print-config``, init, spin, a clear exit on a bad parameter,
and shutdown however it ends (house style 4: try/finally with rclpy.try_shutdown)."""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Callable

import rclpy
import rclpy.exceptions
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

EXIT_INVALID_PARAMETER = 2


def print_config(text: str) -> None:
    """Write a params-file YAML to stdout and nothing after it: pybullet's import banner waits in
    the C library's stdout buffer until exit, so stdout goes to /dev/null once the YAML is out
    (the output is meant to be redirected into config/<node>.yaml)."""
    sys.stdout.write(text)
    sys.stdout.flush()
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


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
        executor = make_executor()
        executor.add_node(node)
        try:
            executor.spin()
        except Exception:  # a wait set that fails as Ctrl-C shuts the context down is the shutdown
            if rclpy.ok():
                raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
