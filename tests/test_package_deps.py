"""Every package.xml declares, as a rosdep key, every third-party import its code makes.

Each ament_python package under ros2_ws/src is scanned with ``ast`` (module-level and
function-level imports alike): the imports of its code (library, nodes/, ros/, cli/, launch
files: everything but test/ and setup.py) must be run dependencies (``<exec_depend>`` or
``<depend>``); the imports of its test/ folder must be run or test dependencies
(``<test_depend>``). Standard-library modules are skipped (``sys.stdlib_module_names``), and
so is the package itself. ROSDEP_KEYS is the one table from import name to rosdep key; an
import that is missing from it fails the test too, so a new dependency is declared on purpose.
A package folder that appears later (bite_transfer_bringup) is checked as soon as it exists.
Also: the Apache-2.0 license, in LICENSE and in every package.
"""

from __future__ import annotations

import ast
import os
import re
import sys
from dataclasses import dataclass

import pytest
from catkin_pkg.package import parse_package
from rosproc import ROOT

SRC = os.path.join(ROOT, "ros2_ws", "src")

# Import name -> rosdep key. Keys are those of ros/rosdistro's rosdep/python.yaml where it has
# one; "-pip" keys marked (*) are not in rosdistro: they follow its naming for pip-only
# packages (python3-<name>-pip) and need a local rosdep source until they are upstreamed.
ROSDEP_KEYS = {
    # Debian packages (rosdistro rosdep/python.yaml)
    "cv2": "python3-opencv",
    "matplotlib": "python3-matplotlib",
    "numpy": "python3-numpy",
    "psutil": "python3-psutil",
    "pytest": "python3-pytest",
    "scipy": "python3-scipy",
    "skimage": "python3-skimage",
    "threadpoolctl": "python3-threadpoolctl",
    "tqdm": "python3-tqdm",
    "yaml": "python3-yaml",
    "zstandard": "python3-zstandard",
    # pip-only (rosdistro keys)
    "open3d": "python3-open3d-pip",
    "pybullet": "python3-pybullet-pip",
    "pybullet_data": "python3-pybullet-pip",  # ships in the pybullet wheel
    "trimesh": "python3-trimesh-pip",
    # pip-only, not in rosdistro (*)
    "fcl": "python3-fcl-pip",  # PyPI python-fcl
    "kmedoids": "python3-kmedoids-pip",
    "manifold3d": "python3-manifold3d-pip",
    "mcap": "python3-mcap-pip",  # PyPI mcap (Foxglove's MCAP reader/writer)
    "mediapipe": "python3-mediapipe-pip",
    "ompl": "python3-ompl-pip",  # PyPI ompl (OMPL 2.0 Python bindings)
    "playwright": "python3-playwright-pip",  # PyPI playwright (the web app's browser test)
    "ray": "python3-ray-pip",  # PyPI ray (engines.py's --engine ray)
    "rosbags": "python3-rosbags-pip",
    "starlette": "python3-starlette-pip",  # the web app's server (Debian's python3-starlette is older)
    "torch": "python3-torch-pip",
    "websockets": "python3-websockets-pip",  # the web app's tests (Debian 12's 10.4 has no sync client)
    "uvicorn": "python3-uvicorn-pip",
    # ROS 2 packages: the key is the package name
    **{name: name for name in (
        "action_msgs", "ament_index_python", "builtin_interfaces", "diagnostic_msgs",
        "geometry_msgs", "launch", "launch_ros", "lifecycle_msgs", "rcl_interfaces", "rclpy",
        "rosgraph_msgs", "rosidl_runtime_py", "sensor_msgs", "shape_msgs", "std_msgs", "std_srvs",
        "trajectory_msgs", "unique_identifier_msgs", "visualization_msgs",
    )},
    # This workspace's packages
    **{name: name for name in (
        "bite_transfer_bringup", "bite_transfer_control", "bite_transfer_core", "bite_transfer_msgs",
        "bite_transfer_perception", "bite_transfer_planner",
    )},
}


@dataclass(frozen=True)
class Use:
    module: str  # top-level import name
    path: str  # relative to the package folder
    line: int
    test: bool  # in test/


def python_packages() -> list[str]:
    """The ament_python packages of the workspace (a folder with package.xml and setup.py)."""
    return sorted(d for d in os.listdir(SRC)
                  if os.path.isfile(os.path.join(SRC, d, "package.xml"))
                  and os.path.isfile(os.path.join(SRC, d, "setup.py")))


def imports_of(pkg_dir: str) -> list[Use]:
    """Absolute imports of every .py file of the package but setup.py, at any depth of the AST."""
    uses = []
    for root, dirs, files in os.walk(pkg_dir):
        dirs[:] = sorted(d for d in dirs if d not in ("__pycache__", "build", "install", "log")
                         and not d.startswith("."))
        for name in sorted(files):
            path = os.path.join(root, name)
            rel = os.path.relpath(path, pkg_dir)
            if not name.endswith(".py") or rel == "setup.py":
                continue
            with open(path, encoding="utf-8") as f:
                tree = ast.parse(f.read(), filename=path)
            test = rel.split(os.sep)[0] == "test"
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    uses += [Use(a.name.split(".")[0], rel, node.lineno, test) for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    uses.append(Use(node.module.split(".")[0], rel, node.lineno, test))
    return uses


def missing_dependencies(pkg_dir: str) -> list[str]:
    """One message per undeclared (or unmapped) third-party import of the package."""
    pkg = parse_package(pkg_dir)
    run = {d.name for d in pkg.exec_depends}  # <exec_depend> and <depend>
    test = run | {d.name for d in pkg.test_depends}
    xml = os.path.join(os.path.basename(os.path.abspath(pkg_dir)), "package.xml")
    first: dict[str, dict[bool, Use]] = {}  # module -> {in test/: first use}
    for use in imports_of(pkg_dir):
        if use.module not in sys.stdlib_module_names and use.module != pkg.name:
            first.setdefault(use.module, {}).setdefault(use.test, use)
    problems = []
    for module, uses in sorted(first.items()):
        use = uses.get(False) or uses[True]
        where = f"{use.path}:{use.line}"
        key = ROSDEP_KEYS.get(module)
        if key is None:
            problems.append(f"{pkg.name}: `import {module}` ({where}) has no rosdep key in ROSDEP_KEYS "
                            f"(tests/test_package_deps.py): add it there, then declare the key in {xml}")
        elif False in uses and key not in run:
            problems.append(f"{pkg.name}: `import {module}` ({where}) needs rosdep key '{key}': "
                            f"add <exec_depend>{key}</exec_depend> to {xml}")
        elif False not in uses and key not in test:
            problems.append(f"{pkg.name}: `import {module}` ({where}, a test) needs rosdep key '{key}': "
                            f"add <test_depend>{key}</test_depend> to {xml}")
    return problems


@pytest.mark.parametrize("name", python_packages())
def test_package_xml_declares_every_import(name):
    problems = missing_dependencies(os.path.join(SRC, name))
    assert not problems, "\n".join(problems)


def test_the_scan_covers_every_package():
    names = python_packages()
    for name in ("bite_transfer_core", "bite_transfer_planner", "bite_transfer_control", "bite_transfer_perception"):
        assert name in names
    if os.path.isdir(os.path.join(SRC, "bite_transfer_bringup")):
        assert "bite_transfer_bringup" in names


def test_an_undeclared_import_is_reported(tmp_path):
    """The check itself: a function-level import missing from package.xml fails, naming it."""
    pkg = tmp_path / "demo_pkg"
    (pkg / "demo_pkg").mkdir(parents=True)
    (pkg / "test").mkdir()
    (pkg / "setup.py").write_text("import setuptools\n")
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="3">\n  <name>demo_pkg</name>\n  <version>0.1.0</version>\n'
        '  <description>demo</description>\n  <maintainer email="a@b.dev">A</maintainer>\n'
        '  <license>Apache-2.0</license>\n  <exec_depend>python3-numpy</exec_depend>\n'
        '  <test_depend>python3-pytest</test_depend>\n'
        '  <export><build_type>ament_python</build_type></export>\n</package>\n')
    (pkg / "demo_pkg" / "__init__.py").write_text(
        "import os\nimport numpy as np\n\n\ndef f():\n    from scipy.spatial.transform import Rotation\n"
        "    import rclpy\n    return Rotation, rclpy, np, os\n")
    (pkg / "test" / "test_x.py").write_text("import pytest\nimport yaml\nimport demo_pkg\n")
    problems = missing_dependencies(str(pkg))
    text = "\n".join(problems)
    assert len(problems) == 3, text
    assert ("demo_pkg: `import scipy` (demo_pkg/__init__.py:6) needs rosdep key 'python3-scipy': "
            "add <exec_depend>python3-scipy</exec_depend> to demo_pkg/package.xml") in problems, text
    assert ("demo_pkg: `import rclpy` (demo_pkg/__init__.py:7) needs rosdep key 'rclpy': "
            "add <exec_depend>rclpy</exec_depend> to demo_pkg/package.xml") in problems, text
    assert ("demo_pkg: `import yaml` (test/test_x.py:2, a test) needs rosdep key 'python3-yaml': "
            "add <test_depend>python3-yaml</test_depend> to demo_pkg/package.xml") in problems, text
    # A third-party import the table does not know is reported as such.
    (pkg / "demo_pkg" / "extra.py").write_text("import some_unknown_lib\n")
    assert any("some_unknown_lib` (demo_pkg/extra.py:1) has no rosdep key" in p
               for p in missing_dependencies(str(pkg)))


# --- the package graph -------------------------------------------------------------------

WORKSPACE = {"bite_transfer_msgs", "bite_transfer_core", "bite_transfer_planner", "bite_transfer_control",
             "bite_transfer_perception", "bite_transfer_bringup"}
LIBRARIES = {"bite_transfer_core", "bite_transfer_msgs"}
# The workspace packages each may depend on to run (ARCHITECTURE.md: core <- planner, perception,
# control, independent of each other <- bringup). Tests may use more (<test_depend>).
ALLOWED_RUN = {
    "bite_transfer_msgs": set(),
    "bite_transfer_core": set(),
    "bite_transfer_planner": LIBRARIES,
    "bite_transfer_control": LIBRARIES,
    "bite_transfer_perception": LIBRARIES,
    "bite_transfer_bringup": WORKSPACE - {"bite_transfer_bringup"},
}
ALL_PACKAGES = sorted(d for d in os.listdir(SRC) if os.path.isfile(os.path.join(SRC, d, "package.xml")))


def _deps(name: str, kinds: tuple[str, ...]) -> set[str]:
    pkg = parse_package(os.path.join(SRC, name))
    return {d.name for kind in kinds for d in getattr(pkg, kind)}


@pytest.mark.parametrize("name", ALL_PACKAGES)
def test_run_dependencies_point_one_way(name):
    assert name in ALLOWED_RUN, f"{name}: new package, add it to ALLOWED_RUN"
    run = _deps(name, ("build_depends", "buildtool_depends", "exec_depends")) & WORKSPACE
    assert run <= ALLOWED_RUN[name], f"{name} may not depend on {sorted(run - ALLOWED_RUN[name])} (only tests may)"


def test_no_cycle_through_any_dependency_kind():
    """colcon orders packages by all their dependencies, test ones included: a cycle stops it."""
    kinds = ("build_depends", "buildtool_depends", "exec_depends", "test_depends")
    graph = {name: _deps(name, kinds) & set(ALL_PACKAGES) for name in ALL_PACKAGES}
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            assert state.get(dep) != 1, "dependency cycle: " + " -> ".join(path + [node, dep])
            if dep not in state:
                visit(dep, path + [node])
        state[node] = 2

    for name in ALL_PACKAGES:
        if name not in state:
            visit(name, [])


# --- license -------------------------------------------------------------------------------

def test_license_file_is_apache_2():
    with open(os.path.join(ROOT, "LICENSE"), encoding="utf-8") as f:
        text = f.read()
    assert text.lstrip().startswith("Apache License")
    assert "Version 2.0, January 2004" in text and "http://www.apache.org/licenses/" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert "END OF TERMS AND CONDITIONS" in text
    for n, title in enumerate(["Definitions", "Grant of Copyright License", "Grant of Patent License",
                               "Redistribution", "Submission of Contributions", "Trademarks",
                               "Disclaimer of Warranty", "Limitation of Liability",
                               "Accepting Warranty or Additional Liability"], start=1):
        assert f"{n}. {title}." in text, title


@pytest.mark.parametrize("name", ALL_PACKAGES)
def test_every_package_is_apache_2(name):
    pkg = parse_package(os.path.join(SRC, name))
    assert pkg.package_format == 3
    assert [str(lic) for lic in pkg.licenses] == ["Apache-2.0"], pkg.licenses
    setup_py = os.path.join(SRC, name, "setup.py")
    if os.path.isfile(setup_py):
        with open(setup_py, encoding="utf-8") as f:
            assert re.search(r"""license\s*=\s*["']Apache-2\.0["']""", f.read()), setup_py
