"""graph.py: the shipped feeding graph, each node's argv, every validation error, and the launch
file (parsed with ``ast``: launch is not installed here) against the graph YAML."""

from __future__ import annotations

import ast
import os
import re

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from bite_transfer_bringup import graph as g
from bite_transfer_bringup.api import nodes

PKG = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRAPH_YAML = os.path.join(PKG, "config", "feeding_graph.yaml")
LAUNCH = os.path.join(PKG, "launch", "feeding.launch.py")
FEEDING = ["fake_hardware", "ft_compensator", "admittance_controller", "watchdog", "trajectory_follower",
           "food_perception", "mouth_tracker", "planner", "feeding_coordinator", "web_app"]
PERCEPTION_SHARE = get_package_share_directory("bite_transfer_perception")
MOUTH_CONFIG = "$(find-pkg-share bite_transfer_perception)/config/static_mouth.yaml"


def write(tmp_path, doc, name="graph.yaml") -> str:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return str(path)


def mouth(**more) -> dict:
    return {"name": "static_mouth", "package": "bite_transfer_perception", "executable": "static_mouth", **more}


# --- the shipped graph ----------------------------------------------------------------------------

def test_the_shipped_graph_parses_with_its_types():
    spec = g.parse_graph(GRAPH_YAML)
    assert spec.names == FEEDING
    assert spec.ready_timeout == 180.0 and spec.stop_timeout == g.DEFAULT_STOP_TIMEOUT
    hw = spec.node("fake_hardware")
    assert hw.parameters == {"camera_rate": 5.0, "camera_width": 320, "camera_height": 240, "camera_fx": 307.5,
                             "camera_fy": 307.5, "camera_cx": 159.5, "camera_cy": 119.5, "camera_priority": 44,
                             "head_motion_amplitude": [0.0, 0.01, 0.005], "head_motion_period": 20.0,
                             "command_timeout": 0.2}
    assert type(hw.parameters["camera_rate"]) is float
    assert {n.name: n.realtime for n in spec.nodes if n.realtime} == {
        "fake_hardware": 45, "ft_compensator": 35, "admittance_controller": 35, "watchdog": 40,
        "trajectory_follower": 35, "mouth_tracker": 42}
    assert spec.node("watchdog").parameters == {"ft_timeout": 0.2, "mouth_timeout": 1.0}


def test_the_shipped_graph_streams_timeouts(tmp_path):
    assert g.stream_timeouts(g.parse_graph(GRAPH_YAML)) == {
        "watchdog.ft_timeout": 0.2, "admittance_controller.watchdog_timeout": 0.2,
        "trajectory_follower.watchdog_timeout": 0.2}
    # a graph that sets none, or leaves a node out, has none of them
    doc = {"nodes": [{"name": "watchdog", "package": "bite_transfer_control", "executable": "watchdog",
                      "parameters": {"mouth_timeout": 1.0}}]}
    assert g.stream_timeouts(g.parse_graph(write(tmp_path, doc))) == {}


def test_the_installed_graph_resolves_every_node():
    installed = g.default_graph_path()
    assert installed.endswith("share/bite_transfer_bringup/config/feeding_graph.yaml")
    assert g.parse_graph(installed).nodes == g.parse_graph(GRAPH_YAML).nodes
    spec = g.load_graph(installed)
    for n in spec.nodes:
        assert n.path == nodes.executable_path(n.package, n.executable) and os.access(n.path, os.X_OK)
        share = get_package_share_directory(n.package)
        assert n.parameter_paths and all(f.startswith(share + os.sep) and os.path.isfile(f) for f in n.parameter_paths)
        argv = n.argv()
        assert argv[:4] == [n.path, "--ros-args", "--params-file", n.parameter_paths[0]]
        assert argv[-2:] == ["-r", f"__node:={n.name}"]
    assert spec.node("fake_hardware").argv()[4:26] == [
        "-p", "camera_rate:=5.0", "-p", "camera_width:=320", "-p", "camera_height:=240", "-p", "camera_fx:=307.5",
        "-p", "camera_fy:=307.5", "-p", "camera_cx:=159.5", "-p", "camera_cy:=119.5", "-p", "camera_priority:=44",
        "-p", "head_motion_amplitude:=[0.0, 0.01, 0.005]", "-p", "head_motion_period:=20.0",
        "-p", "command_timeout:=0.2"]


# --- argv -----------------------------------------------------------------------------------------

def test_argv_files_parameters_remappings_and_name(tmp_path):
    os.makedirs(tmp_path / "cfg")
    shipped = open(os.path.join(PERCEPTION_SHARE, "config", "static_mouth.yaml")).read()
    (tmp_path / "cfg" / "m.yaml").write_text(shipped.replace("static_mouth:", "/**:"))  # any node name
    doc = {"nodes": [mouth(
        name="mouth_a", parameter_files=["cfg/m.yaml"],  # relative to the graph file
        parameters={"rate": 20, "position": [0, 0.1, 0.5], "frame_id": "5", "flag": True, "nested": {"x": 1e-5}},
        remappings={"/mouth_state": "/m2", "__ns": "/robot"})]}
    n = g.load_graph(write(tmp_path, doc)).node("mouth_a")
    assert n.namespace == "/robot"
    assert n.argv() == [
        nodes.executable_path("bite_transfer_perception", "static_mouth"), "--ros-args",
        "--params-file", str(tmp_path / "cfg" / "m.yaml"),
        "-p", "rate:=20", "-p", "position:=[0.0, 0.1, 0.5]", "-p", "frame_id:='5'", "-p", "flag:=true",
        "-p", "nested.x:=1e-05", "-r", "/mouth_state:=/m2", "-r", "__ns:=/robot", "-r", "__node:=mouth_a"]
    # the shipped file has a section for `static_mouth` only: for a node renamed, rcl would apply none of it
    doc["nodes"][0]["parameter_files"] = [MOUTH_CONFIG]
    with pytest.raises(ValueError, match=r"nodes\[0\] \(mouth_a\)\.parameter_files\[0\]: .*static_mouth\.yaml has "
                                         r"no section for node 'mouth_a' \(its sections: static_mouth\)"):
        g.load_graph(write(tmp_path, doc))
    doc["nodes"][0]["remappings"] = {}
    with pytest.raises(ValueError, match="no section"):
        g.load_graph(write(tmp_path, doc))
    doc["nodes"][0]["name"] = "static_mouth"
    assert g.load_graph(write(tmp_path, doc)).node("static_mouth").parameter_paths == (
        os.path.join(PERCEPTION_SHARE, "config", "static_mouth.yaml"),)


def test_rcl_reads_each_rendered_value_with_its_type():
    """The -p strings as rclpy parses them (a node of its own context, parameters from overrides)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    values = {"f": 5.0, "mixed": [0, 0.01], "s": "5", "q": "it's: a [list]", "b": False, "ints": [1, 2],
              "small": 1e-05, "inf": float("inf"), "strs": ["a", "b c"], "empty": "", "t": "true", "neg": -3}
    spec = g.NodeSpec(name="render_probe", package="p", executable="e", parameters=values)
    context = Context()
    rclpy.init(args=spec.ros_args(), context=context)
    try:
        node = rclpy.create_node("render_probe", context=context, automatically_declare_parameters_from_overrides=True,
                                 start_parameter_services=False, enable_rosout=False)
        got = {k: node.get_parameter(k) for k in values}
        node.destroy_node()
    finally:
        context.try_shutdown()
    T = Parameter.Type
    assert {k: p.type_ for k, p in got.items()} == {
        "f": T.DOUBLE, "mixed": T.DOUBLE_ARRAY, "s": T.STRING, "q": T.STRING, "b": T.BOOL, "ints": T.INTEGER_ARRAY,
        "small": T.DOUBLE, "inf": T.DOUBLE, "strs": T.STRING_ARRAY, "empty": T.STRING, "t": T.STRING, "neg": T.INTEGER}
    assert {k: list(p.value) if k in ("mixed", "ints", "strs") else p.value for k, p in got.items()} == {
        **values, "mixed": [0.0, 0.01]}


def test_select_and_override(tmp_path):
    watchdog = {"name": "wd", "package": "bite_transfer_control", "executable": "watchdog"}
    path = write(tmp_path, {"nodes": [mouth(parameters={"rate": 20.0}), watchdog,
                                      mouth(name="off", enabled=False)]})
    assert g.parse_graph(path).names == ["static_mouth", "wd"]  # `enabled: false` leaves it out
    assert g.load_graph(path, only=["wd"]).names == ["wd"]
    assert g.load_graph(path, exclude=["wd"]).names == ["static_mouth"]
    spec = g.load_graph(path, overrides=g.parse_sets(["static_mouth.rate:=5.0", "static_mouth.width:=0.05",
                                                      "wd.max_force:=[1, 2.5]", "static_mouth.frame_id:='7'"]))
    assert spec.node("static_mouth").parameters == {"rate": 5.0, "width": 0.05, "frame_id": "7"}
    assert spec.node("wd").parameters == {"max_force": [1, 2.5]}
    assert "max_force:=[1.0, 2.5]" in spec.node("wd").argv()
    for kwargs, message in (({"only": ["nope"]}, r"--only: no node \['nope'\] .* \(it has: static_mouth, wd\)"),
                            ({"exclude": ["off"]}, r"--exclude: no node \['off'\]"),
                            ({"overrides": {"x": {"a": 1}}}, r"--set: no node \['x'\]"),
                            ({"exclude": ["wd", "static_mouth"]}, "leave no node to start")):
        with pytest.raises(ValueError, match=message):
            g.load_graph(path, **kwargs)


def test_parse_set():
    assert g.parse_set("fake_hardware.camera_rate:=0.0") == ("fake_hardware", "camera_rate", 0.0)
    assert g.parse_set("n.a.b:=[0.0, 1]") == ("n", "a.b", [0.0, 1])
    assert g.parse_set("n.s:='5'") == ("n", "s", "5")
    assert g.parse_set("n.s:=") == ("n", "s", "")
    for bad, message in (("camera_rate:=1.0", "expected node.param:=value"), ("n.x=1", "expected node.param"),
                         ("n.x:={a: 1}", "dict .* is not a ROS parameter value"), ("n.x:=[", "not YAML"),
                         ("n.x:=[]", "empty list")):
        with pytest.raises(ValueError, match=message):
            g.parse_set(bad)


# --- validation errors ----------------------------------------------------------------------------

BAD = [
    ({"nodes": [mouth()], "extra": 1}, r"graph\.yaml: unknown key\(s\) \['extra'\]"),
    ({"nodes": [mouth(prio=3)]}, r"nodes\[0\] \(static_mouth\): unknown key\(s\) \['prio'\]"),
    ({"nodes": [{"name": "a", "executable": "x"}]}, r"nodes\[0\] \(a\)\.package: missing"),
    ({"nodes": [{"name": "a", "package": "bite_transfer_control"}]}, r"nodes\[0\] \(a\)\.executable: missing"),
    ({"nodes": [mouth(package="no_such_pkg")]}, r"nodes\[0\] \(static_mouth\)\.package: unknown package 'no_such_pkg'"),
    ({"nodes": [mouth(executable="feeding_robot")]},
     r"\.executable: package 'bite_transfer_perception' has no executable 'feeding_robot' \(it has: food_perception, "
     r"mouth_tracker, static_mouth; leave the node out with --exclude static_mouth\)"),
    ({"nodes": [mouth(parameter_files=["missing.yaml"])]}, r"\.parameter_files\[0\]: no such file .*/missing\.yaml"),
    ({"nodes": [mouth(parameter_files=["$(find-pkg-share nope_pkg)/a.yaml"])]},
     r"parameter_files\[0\]: \$\(find-pkg-share nope_pkg\): unknown package"),
    ({"nodes": [mouth(parameter_files=["$(env HOME)/a.yaml"])]}, r"parameter_files\[0\]: .*unsupported substitution"),
    ({"nodes": [mouth(parameter_files=[3])]}, r"\.parameter_files: expected a list of paths"),
    ({"nodes": [mouth(realtime=0)]}, r"\.realtime: expected a SCHED_FIFO priority, an integer in \[1, 99\], got 0"),
    ({"nodes": [mouth(realtime=100)]}, r"\.realtime: .* got 100"),
    ({"nodes": [mouth(realtime="high")]}, r"\.realtime: .* got 'high'"),
    ({"nodes": [mouth(realtime=45.0)]}, r"\.realtime: .* got 45\.0"),
    ({"nodes": [mouth(realtime=True)]}, r"\.realtime: .* got True"),
    ({"nodes": [mouth(), mouth()]}, r"nodes\[1\]\.name: duplicate node name 'static_mouth' \(also nodes\[0\]\)"),
    ({"nodes": [mouth(name="2bad")]}, r"nodes\[0\]\.name: expected a ROS node name"),
    ({"nodes": [mouth(name=None)]}, r"nodes\[0\]\.name: expected a ROS node name"),
    ({"nodes": [mouth(remappings={"__node": "x"})]}, r"\.remappings: __node is the node's name"),
    ({"nodes": [mouth(remappings=["a", "b"])]}, r"\.remappings: expected a mapping from: to"),
    ({"nodes": [mouth(parameters={"rate": []})]}, r"\.parameters\.rate: an empty list has no ROS parameter type"),
    ({"nodes": [mouth(parameters={"p": [1, "a"]})]}, r"\.parameters\.p: a list must hold .* one kind"),
    ({"nodes": [mouth(parameters={"p": None})]}, r"\.parameters\.p: NoneType None is not a ROS parameter value"),
    ({"nodes": [mouth(parameters=[1])]}, r"\.parameters: expected a mapping"),
    ({"nodes": [mouth(env={"A": True})]}, r"\.env: expected a mapping NAME: value"),
    ({"nodes": [mouth(enabled="yes")]}, r"\.enabled: expected true or false"),
    ({"ready_timeout": 0, "nodes": [mouth()]}, r"ready_timeout: expected a number > 0, got 0"),
    ({"stop_timeout": "8", "nodes": [mouth()]}, r"stop_timeout: expected a number > 0, got '8'"),
    ({"nodes": []}, r"nodes: expected a non-empty list"),
    ({"nodes": ["static_mouth"]}, r"nodes\[0\]: expected a mapping"),
    ("nodes: [a, b", r"not YAML"),
    ("- 1\n", r"expected a mapping with `nodes:`, got list"),
]


@pytest.mark.parametrize("doc,message", BAD, ids=[re.sub(r"\W+", "_", m)[:40] for _, m in BAD])
def test_a_bad_graph_file_names_the_field(tmp_path, doc, message):
    path = write(tmp_path, doc)
    with pytest.raises(ValueError, match=message) as exc:
        g.load_graph(path)
    assert str(exc.value).startswith(path)


def test_every_unresolvable_node_is_reported_at_once(tmp_path):
    path = write(tmp_path, {"nodes": [mouth(executable="a1"), mouth(name="ok"), mouth(name="m3", executable="a3")]})
    with pytest.raises(ValueError) as exc:
        g.load_graph(path)
    lines = str(exc.value).splitlines()
    assert len(lines) == 2 and "(static_mouth).executable" in lines[0] and "(m3).executable" in lines[1]
    assert g.load_graph(path, only=["ok"]).names == ["ok"]  # the others are not looked up
    with pytest.raises(ValueError, match="cannot read the graph file"):
        g.load_graph(tmp_path / "none.yaml")


# --- the launch file against the graph YAML --------------------------------------------------------

LAUNCH_KEYS = {"package", "executable", "name", "parameters", "remappings", "prefix", "additional_env", "output"}


def _typed(v):
    """A value with its types, so that 5 != 5.0 and [1] != [1.0] compare unequal."""
    if isinstance(v, dict):
        return {k: _typed(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_typed(x) for x in v]
    return (type(v).__name__, v)


def launch_nodes(path: str) -> list[dict]:
    """The Node(...) actions of a launch file, each in the graph YAML's terms (parameter files as
    ``$(find-pkg-share <pkg>)/config/<file>``, priorities from ``prefix="chrt -f P"``)."""
    tree = ast.parse(open(path, encoding="utf-8").read(), filename=path)
    shares = {}  # variable -> package (x = get_package_share_directory("pkg"))

    def share_of(call) -> str | None:
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "get_package_share_directory":
            return ast.literal_eval(call.args[0])
        return None
    for a in ast.walk(tree):
        if isinstance(a, ast.Assign) and share_of(a.value) and isinstance(a.targets[0], ast.Name):
            shares[a.targets[0].id] = share_of(a.value)

    def path_of(e) -> str:
        if isinstance(e, ast.Call) and ast.unparse(e.func) == "os.path.join":
            return "/".join(path_of(x) for x in e.args)
        if share_of(e) or (isinstance(e, ast.Name) and e.id in shares):
            return f"$(find-pkg-share {share_of(e) or shares[e.id]})"
        return ast.literal_eval(e)
    out = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node"):
            continue
        kw = {k.arg: k.value for k in call.keywords}
        assert set(kw) <= LAUNCH_KEYS, f"{path}: Node() with {sorted(set(kw) - LAUNCH_KEYS)}: not compared"
        files, params = [], {}
        for e in (kw["parameters"].elts if "parameters" in kw else []):
            if isinstance(e, ast.Dict):
                params.update(ast.literal_eval(e))
            else:
                files.append(path_of(e))
        prefix = ast.literal_eval(kw["prefix"]) if "prefix" in kw else None
        m = re.fullmatch(r"chrt -f (\d+)", prefix or "chrt -f 0")
        n = re.fullmatch(r"nice -n (-?\d+)", prefix or "")
        assert m or n, f"{path}: prefix {prefix!r} is not `chrt -f <priority>` or `nice -n <niceness>`"
        out.append({"name": ast.literal_eval(kw["name"]), "package": ast.literal_eval(kw["package"]),
                    "executable": ast.literal_eval(kw["executable"]), "parameter_files": files,
                    "parameters": _typed(params),
                    "remappings": [tuple(r) for r in ast.literal_eval(kw.get("remappings", ast.List(elts=[])))],
                    "realtime": int(m.group(1)) or None if m else None, "nice": int(n.group(1)) if n else 0,
                    "env": ast.literal_eval(kw["additional_env"]) if "additional_env" in kw else {}})
    return out


def graph_nodes(path: str) -> list[dict]:
    return [{"name": n.name, "package": n.package, "executable": n.executable,
             "parameter_files": list(n.parameter_files), "parameters": _typed(n.parameters),
             "remappings": list(n.remappings), "realtime": n.realtime, "nice": n.nice, "env": n.env}
            for n in g.parse_graph(path).nodes]


def differences(graph_yaml: str, launch_file: str) -> list[str]:
    """What the launch file and the graph YAML disagree on, one line each."""
    a = {n["name"]: n for n in graph_nodes(graph_yaml)}
    b = {n["name"]: n for n in launch_nodes(launch_file)}
    out = [f"{name}: only in the graph YAML" for name in a if name not in b]
    out += [f"{name}: only in the launch file" for name in b if name not in a]
    for name in (n for n in a if n in b):
        out += [f"{name}.{k}: {a[name][k]!r} (YAML) != {b[name][k]!r} (launch)" for k in a[name]
                if a[name][k] != b[name][k]]
    if not out and list(a) != list(b):
        out.append(f"order: {list(a)} (YAML) != {list(b)} (launch)")
    return out


def test_the_launch_file_starts_the_same_graph():
    assert [n["name"] for n in launch_nodes(LAUNCH)] == FEEDING
    assert differences(GRAPH_YAML, LAUNCH) == []


def test_a_launch_file_that_differs_is_caught(tmp_path):
    text = open(LAUNCH).read()
    changes = [
        ('prefix="chrt -f 40"', 'prefix="chrt -f 41"', "watchdog.realtime: 40 (YAML) != 41 (launch)"),
        ('"camera_rate": 5.0', '"camera_rate": 5', "fake_hardware.parameters"),
        ('{"watchdog_timeout": 0.2}', '{"watchdog_timeout": 0.2, "x": 1}', "admittance_controller.parameters"),
        ('"config", "planner.yaml"', '"config", "planner2.yaml"', "planner.parameter_files"),
        ('executable="mouth_tracker"', 'executable="static_mouth"', "mouth_tracker.executable"),
        ('name="food_perception"', 'name="food"', "food_perception: only in the graph YAML"),
        ('output="screen"),\n    ])', 'remappings=[("/a", "/b")], output="screen"),\n    ])',
         "web_app.remappings: [] (YAML) != [('/a', '/b')] (launch)"),
    ]
    for old, new, expected in changes:
        assert text.count(old) >= 1, old
        changed = write(tmp_path, text.replace(old, new, 1), "changed.launch.py")
        found = differences(GRAPH_YAML, changed)
        assert any(expected in d for d in found), (expected, found)
    # and a graph YAML that differs from the launch file
    doc = open(GRAPH_YAML).read().replace("parameters: {ft_timeout: 0.2, mouth_timeout: 1.0}",
                                          "parameters: {ft_timeout: 0.2, mouth_timeout: 1.0}\n"
                                          "    remappings: {/mouth_state: /sim/mouth_state}")
    assert differences(write(tmp_path, doc), LAUNCH) == [
        "watchdog.remappings: [('/mouth_state', '/sim/mouth_state')] (YAML) != [] (launch)"]


def test_nice_is_validated_and_prefixes_the_node(tmp_path):
    from bite_transfer_bringup.supervisor import Graph

    spec = g.load_graph(GRAPH_YAML)
    assert spec.node("planner").nice == 10 and spec.node("food_perception").nice == 5
    graph = Graph(spec, kill_with_parent=False)
    assert graph._prefix(spec.node("planner"), fifo=True)[-3:] == ["nice", "-n", "10"]
    for bad, text in ((20, "got 20"), (-21, "got -21"), (2.5, "got 2.5"), (True, "got True")):
        path = tmp_path / "g.yaml"
        path.write_text(f"nodes:\n  - {{name: m, package: bite_transfer_perception, executable: static_mouth, "
                        f"nice: {str(bad).lower() if isinstance(bad, bool) else bad}}}\n")
        with pytest.raises(ValueError, match=r"\.nice: expected a niceness.*" + text):
            g.load_graph(str(path))
    path.write_text("nodes:\n  - {name: m, package: bite_transfer_perception, executable: static_mouth, "
                    "nice: 5, realtime: 30}\n")
    with pytest.raises(ValueError, match="nice has no effect"):
        g.load_graph(str(path))
