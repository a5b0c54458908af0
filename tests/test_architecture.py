"""The import-linter contracts of pyproject.toml hold, and they catch a deliberate violation.

`lint-imports` runs on the source tree (ros2_ws/src/<pkg>, not the colcon install), so a
package that is not built yet is checked too. The violation tests copy the packages' Python
sources into tmp_path, add one bad import to the copy and run the same `lint-imports` with
the same pyproject.toml on it: the real tree is never modified.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib

import pytest
from rosproc import ROOT

SRC = os.path.join(ROOT, "ros2_ws", "src")
CONFIG = os.path.join(ROOT, "pyproject.toml")
LINT_IMPORTS = os.path.join(os.path.dirname(sys.executable), "lint-imports")
REQUIRED = {  # contract id -> type: each violation case below breaks one of them
    "libraries-import-no-ros": "forbidden",
    "shells-not-imported-by-libraries": "protected",
    "core-imports-no-project-package": "forbidden",
    "nothing-imports-bringup": "forbidden",
    "planner-control-perception-independent": "independence",
    "no-cycles": "acyclic_siblings",
}


def _root_packages() -> list[str]:
    with open(CONFIG, "rb") as f:
        return tomllib.load(f)["tool"]["importlinter"]["root_packages"]


def _lint(pythonpath: list[str], *contracts: str) -> subprocess.CompletedProcess:
    """Run lint-imports with the repository's config, finding packages only on ``pythonpath``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(pythonpath))
    argv = [LINT_IMPORTS, "--config", CONFIG, "--no-cache", "--no-logo"]
    for c in contracts:
        argv += ["--contract", c]
    return subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def _source_path(tmp_path, copy: bool = False) -> list[str]:
    """PYTHONPATH entries for the root packages' sources (copied into tmp_path if ``copy``).

    A root package without sources yet (bite_transfer_bringup while it is being written) is
    an empty stub package, so the config stays the real one.
    """
    path = []
    for name in _root_packages():
        src = os.path.join(SRC, name, name)
        if copy or not os.path.isfile(os.path.join(src, "__init__.py")):
            dst = tmp_path / "src" / name
            if os.path.isfile(os.path.join(src, "__init__.py")):
                shutil.copytree(src, dst / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            else:
                (dst / name).mkdir(parents=True)
                (dst / name / "__init__.py").write_text("")
            path.append(str(dst))
        else:
            path.append(os.path.join(SRC, name))
    return path


def test_contracts_hold_on_the_source_tree(tmp_path):
    assert os.path.isfile(LINT_IMPORTS), "import-linter is not installed in .venv (make setup)"
    res = _lint(_source_path(tmp_path))
    out = res.stdout + res.stderr
    assert res.returncode == 0 and "BROKEN" not in out, out
    assert re.search(r"Contracts: \d+ kept, 0 broken", out), out


def test_the_issue_contracts_are_configured():
    with open(CONFIG, "rb") as f:
        cfg = tomllib.load(f)["tool"]["importlinter"]
    types = {c["id"]: c["type"] for c in cfg["contracts"]}
    assert len(types) == len(cfg["contracts"]), "contract ids must be unique"
    assert {k: types.get(k) for k in REQUIRED} == REQUIRED, types
    assert cfg["include_external_packages"] is True  # so that rclpy and the messages can be named
    # Function-level and TYPE_CHECKING imports count: nothing is excluded.
    assert not cfg.get("exclude_type_checking_imports", False)


def _in_function(statement: str) -> str:
    """A module whose only import is at function level (grimp counts those too)."""
    return f"def f():\n    {statement}\n"


# (contract id, package, {new module in that package: its source}, text the report must show)
VIOLATIONS = {
    "library-imports-rclpy": (
        "libraries-import-no-ros", "bite_transfer_core",
        {"_violation.py": _in_function("import rclpy")},
        "bite_transfer_core._violation -> rclpy"),
    "library-imports-messages": (
        "libraries-import-no-ros", "bite_transfer_control",
        {"_violation.py": "from geometry_msgs.msg import Pose\n"},
        "bite_transfer_control._violation -> geometry_msgs"),
    "library-imports-ros-conversions": (
        "shells-not-imported-by-libraries", "bite_transfer_planner",
        {"_violation.py": _in_function("from bite_transfer_planner.ros import conversions")},
        "bite_transfer_planner._violation -> bite_transfer_planner.ros.conversions"),
    "core-imports-planner": (
        "core-imports-no-project-package", "bite_transfer_core",
        {"_violation.py": _in_function("from bite_transfer_planner import pipeline")},
        "bite_transfer_core._violation -> bite_transfer_planner.pipeline"),
    "control-imports-planner": (
        "planner-control-perception-independent", "bite_transfer_control",
        {"_violation.py": _in_function("from bite_transfer_planner.scene import Scene")},
        "bite_transfer_control._violation -> bite_transfer_planner.scene"),
    "perception-imports-bringup": (
        "nothing-imports-bringup", "bite_transfer_perception",
        {"_violation.py": "import bite_transfer_bringup\n"},
        "bite_transfer_perception._violation -> bite_transfer_bringup"),
    # Two sibling modules: one imports the other at module level, which imports it back in a function.
    "function-level-cycle": (
        "no-cycles", "bite_transfer_core",
        {"_cycle_a.py": "from bite_transfer_core import _cycle_b\n",
         "_cycle_b.py": _in_function("from bite_transfer_core import _cycle_a")},
        "No cycles are allowed in bite_transfer_core."),
}


@pytest.mark.parametrize("case", sorted(VIOLATIONS))
def test_a_deliberate_violation_breaks_its_contract(tmp_path, case):
    contract, package, modules, expected = VIOLATIONS[case]
    before = _lint(_source_path(tmp_path / "real"), contract)  # the real tree
    copy = _source_path(tmp_path / "copy", copy=True)
    for module, source in modules.items():
        target = tmp_path / "copy" / "src" / package / package / module
        assert not target.exists(), target
        target.write_text(source)
    after = _lint(copy, contract)  # the copy with the one bad import
    out = after.stdout + after.stderr
    assert after.returncode != 0 and "BROKEN" in out, out
    assert expected in out, out
    # The failure is the injected import's, not one the real tree already has.
    assert expected not in before.stdout + before.stderr, before.stdout
