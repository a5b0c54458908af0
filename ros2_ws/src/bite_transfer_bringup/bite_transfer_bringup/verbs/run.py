"""``bite-transfer run <package> <node> [args]``: start a node of the workspace (like ``ros2 run``).

Everything after ``<package> <node>`` reaches the node untouched (``--ros-args -p x:=1 ...``).
An unknown package or node prints the known ones on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys

from bite_transfer_bringup.api import nodes

EXIT_UNKNOWN = 2


class RunVerb:
    """The ``run`` verb."""

    description = "start a node of the workspace (like `ros2 run`)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("package")
        parser.add_argument("executable")
        parser.add_argument("argv", nargs="*", help="arguments for the node, e.g. --ros-args -p name:=value")

    def parse_passthrough(self, argv: list[str]) -> argparse.Namespace | None:
        """With ``<package> <node>`` given, the rest is the node's, whatever it looks like:
        no argparse (it would take ``--ros-args`` or ``-h`` for its own).  None: parse as usual."""
        if len(argv) < 2:
            return None
        return argparse.Namespace(package=argv[0], executable=argv[1], argv=list(argv[2:]))

    def main(self, args: argparse.Namespace) -> int:
        try:
            path = nodes.executable_path(args.package, args.executable)
        except nodes.UnknownPackage:
            print(f"bite-transfer run: unknown package '{args.package}'. Known nodes:", file=sys.stderr)
            print(nodes.format_nodes(nodes.workspace_nodes()), file=sys.stderr)
            return EXIT_UNKNOWN
        except nodes.UnknownExecutable:
            print(f"bite-transfer run: package '{args.package}' has no node '{args.executable}'. "
                  f"Known nodes:", file=sys.stderr)
            print(nodes.format_nodes(nodes.workspace_nodes()), file=sys.stderr)
            return EXIT_UNKNOWN
        nodes.exec_node(path, args.argv)
        return 0  # pragma: no cover (exec does not return)
