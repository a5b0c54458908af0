"""The workspace layout of ARCHITECTURE.md: the interface package and five ament_python packages,
each complete and installable."""

import configparser
import os

import pytest
from ament_index_python.packages import get_package_share_directory
from catkin_pkg.package import parse_package
from rosproc import ROOT

SRC = os.path.join(ROOT, "ros2_ws", "src")
PY_PACKAGES = ["bite_transfer_core", "bite_transfer_planner", "bite_transfer_perception", "bite_transfer_control",
               "bite_transfer_bringup"]
# Packages with nodes, whose parameters are installed from config/*.yaml.
CONFIG_PACKAGES = ["bite_transfer_planner", "bite_transfer_perception", "bite_transfer_control"]


def test_top_level_files():
    for path in ("README.md", "Makefile", ".ci/run", "env.sh", "requirements.txt", "docker/Dockerfile"):
        assert os.path.isfile(os.path.join(ROOT, path)), path
    assert os.path.isdir(os.path.join(ROOT, "tests"))


def test_ci_runs_the_readme_test_command():
    readme = open(os.path.join(ROOT, "README.md")).read()
    ci = open(os.path.join(ROOT, ".ci", "run")).read()
    assert "make test" in readme and "make test" in ci


def test_msgs_package_is_ament_cmake():
    pkg = parse_package(os.path.join(SRC, "bite_transfer_msgs"))
    assert pkg.package_format == 3
    assert pkg.get_build_type() == "ament_cmake"
    assert "rosidl_interface_packages" in [g.name for g in pkg.member_of_groups]


@pytest.mark.parametrize("name", PY_PACKAGES)
def test_python_package_layout(name):
    root = os.path.join(SRC, name)
    pkg = parse_package(root)
    assert pkg.name == name and pkg.package_format == 3
    assert pkg.get_build_type() == "ament_python"
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(root, "setup.cfg"))
    assert cfg["develop"]["script_dir"] == f"$base/lib/{name}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{name}"
    for sub in ("resource/" + name, "setup.py", name + "/__init__.py"):
        assert os.path.isfile(os.path.join(root, sub)), sub
    assert os.path.isdir(os.path.join(root, "test"))
    # Installed into the colcon workspace and registered in the ament index.
    share = get_package_share_directory(name)
    assert os.path.isfile(os.path.join(share, "package.xml"))
    if name in CONFIG_PACKAGES:
        assert os.path.isdir(os.path.join(root, "config"))
        assert sorted(os.listdir(os.path.join(share, "config"))) == sorted(
            f for f in os.listdir(os.path.join(root, "config")) if f.endswith(".yaml"))
