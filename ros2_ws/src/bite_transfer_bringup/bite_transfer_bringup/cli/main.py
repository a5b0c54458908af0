"""``bite-transfer``: the project's command, extensible the way ros2cli is.

Its verbs are Python entry points of the group ``bite_transfer.verbs`` that each package
registers in its setup.py (``entry_points={"bite_transfer.verbs": ["plan = pkg.cli.plan:PlanVerb"]}``),
found through ``importlib.metadata`` (for a colcon ``--symlink-install`` build, in the package's
egg-info: rebuild the package after adding a verb).  A verb is a class; the command creates
one instance and uses (see :class:`Verb`):

* ``description``: one line, shown by ``bite-transfer --help`` and as the verb's help;
* ``add_arguments(parser)``: its options on an ``argparse`` subparser;
* ``main(args) -> int``: run it, return the exit code;
* optionally ``parse_passthrough(argv) -> Namespace | None``: take the verb's arguments
  without argparse (``run`` passes everything after ``<package> <node>`` to the node).

Exit codes: 0 success, 1 no result (the reason on stderr), 2 bad input (an unknown verb or
option, or a ValueError from the verb: "bite-transfer <verb>: invalid input: ..."); verbs
document their own further codes.

    python -m bite_transfer_bringup.cli.main <verb> ...   # what .venv/bin/bite-transfer runs
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import EntryPoint, entry_points
from typing import Protocol

VERB_GROUP = "bite_transfer.verbs"
EXIT_BAD_INPUT = 2


class Verb(Protocol):
    """What a ``bite_transfer.verbs`` entry point's class provides."""

    description: str

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def main(self, args: argparse.Namespace) -> int: ...


def verb_entry_points() -> dict[str, EntryPoint]:
    """{verb name: entry point} of every installed package, sorted by name (the first
    registration wins when two packages register one name)."""
    out: dict[str, EntryPoint] = {}
    for ep in sorted(entry_points(group=VERB_GROUP), key=lambda e: (e.name, e.value)):
        if ep.name in out and out[ep.name].value != ep.value:
            print(f"bite-transfer: verb '{ep.name}' is registered twice ({out[ep.name].value}, {ep.value}); "
                  f"using the first", file=sys.stderr)
        out.setdefault(ep.name, ep)
    return out


def load_verbs(eps: dict[str, EntryPoint]) -> dict[str, Verb]:
    """{name: verb instance}; a verb that cannot be loaded is left out with a warning on stderr
    (a broken package must not take the whole command down)."""
    verbs = {}
    for name, ep in eps.items():
        try:
            verbs[name] = ep.load()()
        except Exception as exc:  # any failure of another package's import
            print(f"bite-transfer: cannot load verb '{name}' ({ep.value}): {type(exc).__name__}: {exc}",
                  file=sys.stderr)
    return verbs


def build_parser(verbs: dict[str, Verb]) -> argparse.ArgumentParser:
    """The ``bite-transfer`` parser with one subparser per verb (``args.verb`` = its name)."""
    parser = argparse.ArgumentParser(
        prog="bite-transfer", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="The bite-transfer stack's command: verbs contributed by the workspace's packages.",
        epilog="Exit codes: 0 success, 1 no result (the reason on stderr), 2 bad input (the message names "
               "the field)\nor an unknown package/node/verb; see each verb's --help for its own.")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="<verb>")
    for name, verb in verbs.items():
        description = getattr(verb, "description", "")
        p = sub.add_parser(name, help=description, description=description,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        verb.add_arguments(p)
    return parser


def parse(argv: list[str], eps: dict[str, EntryPoint] | None = None) -> tuple[Verb, argparse.Namespace]:
    """(the verb, its arguments) for ``argv``; argparse exits with 2 on bad input.

    Only the named verb is loaded when ``argv`` names a known one (fast, and independent of
    the other packages); otherwise all are, for the help or the error message."""
    eps = verb_entry_points() if eps is None else eps
    name = argv[0] if argv and argv[0] in eps else None
    verbs = load_verbs({name: eps[name]} if name else eps)
    verb = verbs.get(name)
    if verb is not None and hasattr(verb, "parse_passthrough"):
        args = verb.parse_passthrough(argv[1:])
        if args is not None:
            args.verb = name
            return verb, args
    args = build_parser(verbs).parse_args(argv)
    return verbs[args.verb], args


def main(argv: list[str] | None = None) -> int:
    """Run ``bite-transfer`` with ``argv`` (default sys.argv[1:]); the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    verb, args = parse(argv)
    try:
        return int(verb.main(args) or 0)
    except ValueError as exc:
        print(f"bite-transfer {args.verb}: invalid input: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
