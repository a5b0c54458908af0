"""The project CLI, ``bite-transfer`` (installed into .venv by ``make setup``).

Subcommands:
  run <package> <node> [args]   start a node (mirrors ``ros2 run``; see noderun.py)
  nodes [--all]                 list the workspace's nodes
"""

from __future__ import annotations

import argparse
import sys

from bite_transfer_planner import noderun


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bite-transfer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    noderun.add_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    # `run` passes everything after <package> <node> through untouched (e.g. --ros-args ...).
    if len(argv) >= 3 and argv[0] == "run":
        args = argparse.Namespace(package=argv[1], executable=argv[2], argv=argv[3:], func=noderun.cmd_run)
    else:
        args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
