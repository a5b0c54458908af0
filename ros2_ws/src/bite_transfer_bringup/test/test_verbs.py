"""The bite-transfer command: verbs discovered through the entry-point group, the generic
verbs run and nodes, exit codes."""

import subprocess
import sys

import pytest
from bite_transfer_bringup.api import nodes
from bite_transfer_bringup.cli import main as cli

# Every verb the README documents, and the class that provides it.
DOCUMENTED = {
    "run": "bite_transfer_bringup.verbs.run:RunVerb",
    "nodes": "bite_transfer_bringup.verbs.nodes:NodesVerb",
    "sample": "bite_transfer_planner.cli.sample:SampleVerb",
    "plan": "bite_transfer_planner.cli.plan:PlanVerb",
    "evaluate": "bite_transfer_planner.cli.evaluate:EvaluateVerb",
    "constraints": "bite_transfer_planner.cli.constraints:ConstraintsVerb",
}


def test_every_documented_verb_is_an_entry_point_of_the_group():
    eps = cli.verb_entry_points()
    assert {name: ep.value for name, ep in eps.items() if name in DOCUMENTED} == DOCUMENTED
    assert all(ep.group == cli.VERB_GROUP == "bite_transfer.verbs" for ep in eps.values())


def test_every_verb_loads_and_has_the_verb_interface(capsys):
    verbs = cli.load_verbs(cli.verb_entry_points())
    assert set(DOCUMENTED) <= set(verbs)
    assert capsys.readouterr().err == ""  # nothing failed to load
    for name, verb in verbs.items():
        assert isinstance(verb.description, str) and verb.description and "\n" not in verb.description, name
        assert callable(verb.add_arguments) and callable(verb.main), name
    parser = cli.build_parser(verbs)
    assert parser.parse_args(["nodes", "--all"]).all is True
    assert parser.parse_args(["plan", "--method", "fixed"]).method == "fixed"
    assert parser.parse_args(["constraints", "evaluate", "--scenes", "3"]).scenes == 3


def test_help_lists_every_verb_with_its_description(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    verbs = cli.load_verbs(cli.verb_entry_points())
    for name in DOCUMENTED:
        assert name in out and verbs[name].description in out, name


def test_unknown_or_missing_verb_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["no_such_verb"])
    assert exc.value.code == 2
    assert "invalid choice: 'no_such_verb'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2
    res = subprocess.run([sys.executable, "-m", "bite_transfer_bringup.cli.main", "no_such_verb"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "invalid choice" in res.stderr


def test_a_value_error_of_a_verb_is_bad_input(capsys, monkeypatch):
    class Bad:
        description = "fails"

        def add_arguments(self, parser):
            parser.add_argument("--x", type=int, default=0)

        def main(self, args):
            raise ValueError(f"x: must be positive, got {args.x}")

    monkeypatch.setattr(cli, "verb_entry_points", lambda: {"bad": _FakeEntryPoint(Bad)})
    assert cli.main(["bad", "--x", "-1"]) == 2
    assert "bite-transfer bad: invalid input: x: must be positive, got -1" in capsys.readouterr().err


def test_a_verb_that_fails_to_load_is_left_out_with_a_warning(capsys):
    class Broken:
        def __init__(self):
            raise ImportError("no module named 'missing_dependency'")

    verbs = cli.load_verbs({"broken": _FakeEntryPoint(Broken), "nodes": cli.verb_entry_points()["nodes"]})
    assert list(verbs) == ["nodes"]
    assert "cannot load verb 'broken'" in capsys.readouterr().err


def test_run_passes_everything_after_package_and_node_through():
    verb, args = cli.parse(["run", "pkg", "exe", "--ros-args", "-p", "x:=1", "--help"])
    assert args.verb == "run" and (args.package, args.executable) == ("pkg", "exe")
    assert args.argv == ["--ros-args", "-p", "x:=1", "--help"]


def test_run_unknown_package_or_node_exits_2_listing_the_known_ones(capsys):
    verb, args = cli.parse(["run", "no_such_package", "x"])
    assert verb.main(args) == 2
    err = capsys.readouterr().err
    assert "unknown package 'no_such_package'" in err and "bite_transfer_perception static_mouth" in err
    verb, args = cli.parse(["run", "bite_transfer_perception", "no_such_node"])
    assert verb.main(args) == 2
    err = capsys.readouterr().err
    assert "has no node 'no_such_node'" in err and "bite_transfer_perception static_mouth" in err


def test_nodes_api():
    found = nodes.workspace_nodes()
    assert "static_mouth" in found["bite_transfer_perception"]
    assert {"planner", "bench_plan"} <= set(found["bite_transfer_planner"])
    assert "bite_transfer_bringup" in found
    assert all(p.startswith(nodes.WORKSPACE_PREFIX) for p in found)
    assert nodes.executable_path("bite_transfer_planner", "planner").endswith("lib/bite_transfer_planner/planner")
    with pytest.raises(nodes.UnknownPackage):
        nodes.executables("no_such_package")
    with pytest.raises(nodes.UnknownExecutable):
        nodes.executable_path("bite_transfer_perception", "no_such_node")
    text = nodes.format_nodes({"a": [], "b": ["x", "y"]})
    assert text.splitlines() == ["a: (no nodes)", "b x", "b y"]


class _FakeEntryPoint:
    """Stands in for an importlib.metadata.EntryPoint whose load() gives ``cls``."""

    def __init__(self, cls):
        self.cls = cls
        self.value = f"test:{cls.__name__}"

    def load(self):
        return self.cls
