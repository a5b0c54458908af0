"""What ``ros2 run`` does, without ros2cli: find the workspace's node executables and exec one.

A node executable is what colcon installs for an ament_python console script:
``<prefix>/lib/<package>/<executable>``, with the package registered in the ament index.
They are found the same way ``ros2 run`` finds them (ament_index_python; compare
ros2run/api/__init__.py).  No rclpy import: this module only locates and starts processes.
"""

from __future__ import annotations

import os
import sys

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_packages_with_prefixes

WORKSPACE_PREFIX = "bite_transfer_"


class UnknownPackage(LookupError):
    """No package of that name is registered in the ament index."""


class UnknownExecutable(LookupError):
    """The package exists but installs no executable of that name."""


def executables(package: str) -> list[str]:
    """Sorted executable names installed for ``package`` (empty if none).

    Raises UnknownPackage when the ament index does not know ``package``.
    """
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise UnknownPackage(package) from None
    libdir = os.path.join(prefix, "lib", package)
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
    """One ``<package> <executable>`` line per node; ``<package>: (no nodes)`` for a package without."""
    lines = []
    for pkg, exes in nodes.items():
        if not exes:
            lines.append(f"{pkg}: (no nodes)")
        for exe in exes:
            lines.append(f"{pkg} {exe}")
    return "\n".join(lines)


def executable_path(package: str, executable: str) -> str:
    """The path of ``executable`` of ``package``.

    Raises UnknownPackage or UnknownExecutable (both LookupError).
    """
    if executable not in executables(package):
        raise UnknownExecutable(f"{package} {executable}")
    return os.path.join(get_package_prefix(package), "lib", package, executable)


def exec_node(path: str, argv: list[str]) -> None:
    """Replace this process with the node at ``path``, its arguments ``argv`` passed untouched."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(path, [path, *argv])
