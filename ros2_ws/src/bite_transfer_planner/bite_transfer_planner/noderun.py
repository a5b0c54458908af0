"""`bite-transfer run` and `bite-transfer nodes`: what `ros2 run` does, without ros2cli.

A node executable is what colcon installs for an ament_python console script:
``<prefix>/lib/<package>/<executable>``, with the package registered in the ament index.
This module finds them the same way ``ros2 run`` does (ament_index_python) and execs them.
No rclpy import: it only locates and starts processes.
"""

from __future__ import annotations

import os
import sys

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_packages_with_prefixes

WORKSPACE_PREFIX = "bite_transfer_"


def executables(package: str) -> list[str]:
    """Sorted executable names installed for ``package`` (empty if none)."""
    libdir = os.path.join(get_package_prefix(package), "lib", package)
    if not os.path.isdir(libdir):
        return []
    return sorted(
        name for name in os.listdir(libdir)
        if os.path.isfile(os.path.join(libdir, name)) and os.access(os.path.join(libdir, name), os.X_OK)
    )


def workspace_nodes(all_packages: bool = False) -> dict[str, list[str]]:
    """{package: [executables]} for the workspace's packages (or every package with some)."""
    out = {}
    for pkg in sorted(get_packages_with_prefixes()):
        if not all_packages and not pkg.startswith(WORKSPACE_PREFIX):
            continue
        exes = executables(pkg)
        if exes or not all_packages:
            out[pkg] = exes
    return out


def format_nodes(nodes: dict[str, list[str]]) -> str:
    lines = []
    for pkg, exes in nodes.items():
        if not exes:
            lines.append(f"{pkg}: (no nodes)")
        for exe in exes:
            lines.append(f"{pkg} {exe}")
    return "\n".join(lines)


def cmd_nodes(args) -> int:
    print(format_nodes(workspace_nodes(args.all)))
    return 0


def cmd_run(args) -> int:
    try:
        exes = executables(args.package)
    except PackageNotFoundError:
        print(f"bite-transfer run: unknown package '{args.package}'. Known nodes:", file=sys.stderr)
        print(format_nodes(workspace_nodes()), file=sys.stderr)
        return 2
    if args.executable not in exes:
        print(f"bite-transfer run: package '{args.package}' has no node '{args.executable}'. "
              f"Known nodes:", file=sys.stderr)
        print(format_nodes(workspace_nodes()), file=sys.stderr)
        return 2
    path = os.path.join(get_package_prefix(args.package), "lib", args.package, args.executable)
    argv = [path, *args.argv]
    sys.stdout.flush()
    os.execv(path, argv)
    return 0  # pragma: no cover (execv does not return)


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("run", help="start a node of the workspace (like `ros2 run`)")
    p.add_argument("package")
    p.add_argument("executable")
    p.add_argument("argv", nargs="*", help="arguments for the node, e.g. --ros-args -p name:=value")
    p.set_defaults(func=cmd_run)
    p = subparsers.add_parser("nodes", help="list the nodes of the workspace")
    p.add_argument("--all", action="store_true", help="every package in the ament index with nodes")
    p.set_defaults(func=cmd_nodes)
