"""``bite-transfer nodes [--all]``: list the nodes of the workspace, one ``<package> <node>`` a line."""

from __future__ import annotations

import argparse

from bite_transfer_bringup.api import nodes


class NodesVerb:
    """The ``nodes`` verb."""

    description = "list the nodes of the workspace"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--all", action="store_true", help="every package in the ament index with nodes")

    def main(self, args: argparse.Namespace) -> int:
        print(nodes.format_nodes(nodes.workspace_nodes(args.all)))
        return 0
