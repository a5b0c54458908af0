"""ros/conversions, ros/request, ros/markers: PlanBite request <-> library types, every bad field
named (plain pytest)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import axis_angle_to_matrix, invert_transform, make_transform
from bite_transfer_msgs.msg import BitePlan, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import Plan, PlanResult, Status, Weights
from bite_transfer_planner.ros import builders, markers, request
from bite_transfer_planner.ros import conversions as conv
from bite_transfer_planner.scene import PRESETS, Scene
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker

PARAMS = PlannerParams()


@pytest.fixture(scope="module")
def scene():
    return Scene.build("carrot", "roll-pitch")


def problem(req, **kw):
    return request.request_to_problem(req, PARAMS, **kw)


def good_request(scene) -> PlanBite.Request:
    return request.request_from_scene(scene, method="ce", seed=3)


def transform(axis, deg, t):
    return make_transform(axis_angle_to_matrix(np.asarray(axis, float), math.radians(deg)), t)


# ----------------------------------------------------------------------------- round trips
def test_pose_round_trip():
    t = transform([1.0, 2.0, -0.5], 73.0, [0.1, -0.2, 0.3])
    back = conv.pose_msg_to_matrix(conv.matrix_to_pose_msg(t), "p")
    np.testing.assert_allclose(back, t, atol=1e-12)
    many = np.stack([t, invert_transform(t), np.eye(4)])
    np.testing.assert_allclose(conv.pose_msgs_to_matrices(conv.matrices_to_pose_msgs(many)), many, atol=1e-12)
    assert conv.matrices_to_pose_msgs(np.zeros((0, 4, 4))) == []


@pytest.mark.parametrize("preset", PRESETS)
def test_request_round_trip_keeps_the_scene(preset):
    scene = Scene.build("carrot", preset, mouth_width=0.05, mouth_height=0.04)
    req = request.request_from_scene(scene, method="comfort", seed=11, timeout=4.0)
    prob = problem(req)
    s = prob.scene
    assert (prob.method, prob.seed, prob.timeout, prob.start_q) == ("comfort", 11, 4.0, None)
    assert prob.food_source == prob.mouth_source == "request"
    # The food in the fork frame is the same body (the canonical frame may differ by T_source_food).
    v_fork = scene.food.vertices @ scene.T_fork_food[:3, :3].T + scene.T_fork_food[:3, 3]
    v_back = s.food.vertices @ s.T_fork_food[:3, :3].T + s.T_fork_food[:3, 3]
    np.testing.assert_allclose(v_back, v_fork, atol=1e-9)
    assert s.food.volume == pytest.approx(scene.food.volume, rel=1e-9)
    assert s.food.food_type == "carrot"
    np.testing.assert_allclose(s.T_base_mouth, scene.T_base_mouth, atol=1e-12)
    assert (s.mouth.width, s.mouth.height, s.mouth.depth) == (0.05, 0.04, PARAMS.mouth_depth)
    np.testing.assert_array_equal(s.food.faces, scene.food.faces)


def test_mesh_in_another_frame_is_reframed():
    """A mesh given in an arbitrary source frame, with p_f for that frame, is the same food on
    the fork; food poses going out are poses of the source frame again."""
    scene = Scene.build("carrot", "yaw")
    t_src_food = transform([0.3, -1.0, 0.2], 40.0, [0.02, -0.01, 0.03])
    msg = conv.food_to_msg(scene.food, scene.T_fork_food @ invert_transform(t_src_food))
    src_vertices = scene.food.vertices @ t_src_food[:3, :3].T + t_src_food[:3, 3]
    msg.mesh = conv.arrays_to_mesh_msg(src_vertices, scene.food.faces)
    food, t_fork_food = conv.food_from_msg(msg)
    v_fork = scene.food.vertices @ scene.T_fork_food[:3, :3].T + scene.T_fork_food[:3, 3]
    np.testing.assert_allclose(food.vertices @ t_fork_food[:3, :3].T + t_fork_food[:3, 3], v_fork, atol=1e-9)
    np.testing.assert_allclose(np.abs(food.vertices.mean(axis=0)), 0.0, atol=2e-3)  # re-centred
    # Output: a plan pose of the canonical frame -> the source frame's pose (mesh stays valid).
    t_mouth_food = transform([0, 1, 0], 20.0, [0.0, 0.01, -0.02])
    plan = Plan("ce", t_mouth_food[None], np.eye(4)[None], np.zeros((1, 7)), np.zeros(1),
                0.1, 0.9, 0.2, 0.3, 1.0)
    out = conv.plan_to_msg(plan, {}, food.T_source_food)
    t_mouth_src = conv.pose_msgs_to_matrices(out.food_poses)[0]
    np.testing.assert_allclose(src_vertices @ t_mouth_src[:3, :3].T + t_mouth_src[:3, 3],
                               food.vertices @ t_mouth_food[:3, :3].T + t_mouth_food[:3, 3], atol=1e-9)


def test_plan_round_trip_and_trajectory():
    rng = np.random.default_rng(0)
    poses = np.stack([transform(rng.normal(size=3), 10.0 * i, rng.normal(size=3) * 0.1) for i in range(5)])
    fork = np.stack([transform(rng.normal(size=3), 7.0 * i, rng.normal(size=3) * 0.1) for i in range(5)])
    joints = rng.uniform(-1, 1, (5, 7))
    times = np.array([0.0, 0.25, 1.5, 2.000000001, 3.75])
    plan = Plan("comfort", poses, fork, joints, times, 0.12, 0.8, 0.33, 1.1, 2.5)
    msg = conv.plan_to_msg(plan, {"sampling": 0.1, "clustering": 0.02, "checking": 0.05, "planning": 0.4,
                                  "total": 0.6})
    assert msg.header.frame_id == "base" and msg.method == "comfort"
    assert list(msg.joint_trajectory.joint_names) == [f"panda_joint{i}" for i in range(1, 8)]
    assert msg.joint_trajectory.points[2].time_from_start.sec == 1
    assert msg.joint_trajectory.points[2].time_from_start.nanosec == 500_000_000
    assert (msg.sampling_time, msg.clustering_time) == (0.1, 0.02)
    assert msg.planning_time == pytest.approx(0.48)  # everything after clustering
    back = conv.plan_from_msg(msg)
    np.testing.assert_allclose(back.food_poses, poses, atol=1e-12)
    np.testing.assert_allclose(back.fork_poses, fork, atol=1e-12)
    np.testing.assert_allclose(back.joints, joints)
    np.testing.assert_allclose(back.times, times, atol=1e-9)
    assert (back.comfort_cost, back.efficiency_cost, back.distance_cost, back.total_cost) == (0.12, 0.8, 0.33, 2.5)


def test_result_to_response_statuses():
    plan = Plan("ce", np.eye(4)[None], np.eye(4)[None], np.zeros((1, 7)), np.zeros(1), 0.1, 0.9, 0.2, 0.3, 1.0)
    ok = conv.result_to_response(PlanResult(Status.SUCCESS, "reached 2 of 3 goals", plan, [plan],
                                            {"sampling": 0.1, "clustering": 0.0, "total": 0.5}))
    assert ok.status == PlanBite.Response.SUCCESS and len(ok.alternatives) == 1
    assert ok.plan.total_cost == 1.0
    back = conv.response_to_result(ok)
    assert back.status is Status.SUCCESS and back.timings["total"] == pytest.approx(0.5)
    for name in ("INVALID_REQUEST", "NO_FEASIBLE_GOALS", "PLANNING_FAILED", "TIMEOUT"):
        r = conv.result_to_response(PlanResult(Status[name], "why"))
        assert r.status == getattr(PlanBite.Response, name) and r.message == "why"
        assert conv.status_name(r.status) == name and r.plan.food_poses == []
    assert conv.status_name(PlanBite.Response.BUSY) == "BUSY"
    assert conv.status_name(200) == "UNKNOWN(200)"


def test_status_enum_equals_the_planbite_constants():
    names = [n for n in dir(PlanBite.Response) if n.isupper() and isinstance(getattr(PlanBite.Response, n), int)]
    assert sorted(names) == sorted(s.name for s in Status)
    for status in Status:
        assert int(status) == getattr(PlanBite.Response, status.name)
    assert f"{Status.TIMEOUT}: why" == "TIMEOUT: why" and str(Status.BUSY) == "BUSY"  # names in messages


def test_defaults_of_empty_fields(scene):
    req = good_request(scene)
    req.method = ""
    prob = problem(req, default_method="distance")
    assert prob.method == "distance" and prob.timeout is None
    assert prob.weights == Weights()
    assert problem(req, default_timeout=7.0).timeout == 7.0
    req.weights.beta_c = 3.0
    assert problem(req).weights == Weights(0.0, 3.0, 0.0)  # not all zero: all three as given
    assert conv.weights_to_msg(Weights(beta_c=2.0), PARAMS).beta_e == PARAMS.beta_e


def test_start_joint_state_any_order_fingers_ignored(scene):
    q = np.linspace(-0.5, 0.5, 7)
    req = good_request(scene)
    names = [f"panda_joint{i}" for i in (3, 1, 7, 2, 5, 4, 6)]
    req.start.name = names + ["panda_finger_joint1", "panda_finger_joint2"]
    req.start.position = [float(q[int(n[-1]) - 1]) for n in names] + [0.02, 0.02]
    np.testing.assert_allclose(problem(req).start_q, q)
    np.testing.assert_allclose(conv.start_from_msg(conv.start_to_msg(q)), q)


# ----------------------------------------------------------------------------- bad fields
def _set(req, path: str, value):
    obj = req
    parts = path.split(".")
    for p in parts[:-1]:
        obj = getattr(obj, p)
    setattr(obj, parts[-1], value)


def _bad_requests(scene):
    """(label, mutate(req), text the message must start with)."""
    def drop_face(r):
        r.food.mesh.triangles = list(r.food.mesh.triangles)[:-1]

    def nan_vertex(r):
        r.food.mesh.vertices[0] = Point(x=math.nan, y=0.0, z=0.0)

    def bad_index(r):
        r.food.mesh.triangles[0].vertex_indices[0] = 10_000

    def empty_triangles(r):
        r.food.mesh.triangles = []

    def scale_mesh(k):
        def f(r):
            r.food.mesh.vertices = [Point(x=p.x * k, y=p.y * k, z=p.z * k) for p in r.food.mesh.vertices]
        return f

    def huge_mesh(r):
        r.food.mesh.vertices = list(r.food.mesh.vertices) + [Point(x=0.0, y=0.0, z=0.0)] * 30_000

    def start_names(names, pos):
        def f(r):
            r.start.name = names
            r.start.position = pos
        return f

    arm = [f"panda_joint{i}" for i in range(1, 8)]
    zeros = [0.0] * 7
    return [
        ("food mesh without triangles", empty_triangles, "food.mesh: empty mesh"),
        ("non-watertight mesh", drop_face, "food.mesh: mesh is not watertight"),
        ("NaN vertex", nan_vertex, "food.mesh.vertices"),
        ("face index out of range", bad_index, "food.mesh.faces"),
        ("NaN pose_on_fork quaternion", lambda r: _set(r, "food.pose_on_fork.orientation.x", math.nan),
         "food.pose_on_fork.orientation"),
        ("non-unit pose_on_fork quaternion", lambda r: _set(r, "food.pose_on_fork.orientation.w", 2.0),
         "food.pose_on_fork.orientation: not a unit quaternion"),
        ("NaN pose_on_fork position", lambda r: _set(r, "food.pose_on_fork.position.z", math.nan),
         "food.pose_on_fork.position"),
        ("NaN mouth quaternion", lambda r: _set(r, "mouth.pose.orientation.w", math.nan), "mouth.pose.orientation"),
        ("non-unit mouth quaternion", lambda r: _set(r, "mouth.pose.orientation.z", 0.9),
         "mouth.pose.orientation: not a unit quaternion"),
        ("inf mouth position", lambda r: _set(r, "mouth.pose.position.x", math.inf), "mouth.pose.position"),
        ("negative mouth width", lambda r: _set(r, "mouth.width", -0.01), "mouth.width"),
        ("zero mouth height", lambda r: _set(r, "mouth.height", 0.0), "mouth.height"),
        ("NaN mouth width", lambda r: _set(r, "mouth.width", math.nan), "mouth.width"),
        ("mouth in a camera frame", lambda r: _set(r, "mouth.header.frame_id", "camera_link"),
         "mouth.header.frame_id"),
        ("unknown method", lambda r: _set(r, "method", "teleport"), "method: unknown 'teleport'"),
        ("negative timeout", lambda r: _set(r, "timeout", -1.0), "timeout"),
        ("NaN timeout", lambda r: _set(r, "timeout", math.nan), "timeout"),
        ("negative weight", lambda r: _set(r, "weights.beta_c", -1.0), "weights.beta_c"),
        ("wrong joints", start_names(["joint_a"] + arm[1:], zeros), "start.name: unexpected joint 'joint_a'"),
        ("missing joint", start_names(arm[:6], zeros[:6]), "start.name: missing panda_joint7"),
        ("duplicate joint", start_names(arm + ["panda_joint1"], zeros + [0.0]), "start.name: joint 'panda_joint1'"),
        ("positions/names mismatch", start_names(arm, zeros[:5]), "start.position: 5 values for 7 names"),
        ("NaN joint", start_names(arm, [0.0, math.nan] + zeros[2:]), "start.position: panda_joint2"),
        # physical bounds (validation.py)
        ("food in millimetres", scale_mesh(1000.0), "food.mesh.vertices: bounding box"),
        ("a grain of food", scale_mesh(0.01), "food.mesh.vertices: bounding box"),
        ("huge mesh", huge_mesh, "food.mesh.vertices: 30034 vertices, expected 4 .. 20000"),
        ("food far from the fork", lambda r: _set(r, "food.pose_on_fork.position.z", 0.5),
         "food.pose_on_fork.position"),
        ("mouth 3 m away", lambda r: _set(r, "mouth.pose.position.x", 3.0), "mouth.pose.position: 3."),
        ("a 20 cm mouth", lambda r: _set(r, "mouth.width", 0.2), "mouth.width: 0.2 m is outside"),
        ("a 0.1 mm mouth", lambda r: _set(r, "mouth.height", 0.0001), "mouth.height: 0.0001 m is outside"),
        ("absurd weight", lambda r: _set(r, "weights.gamma_c", 1e9),
         "weights.gamma_c: must be finite and in [0, 1000]"),
        ("a day-long timeout", lambda r: _set(r, "timeout", 86400.0), "timeout: must be a finite number of seconds in"),
    ]


@pytest.mark.parametrize("index", range(32))
def test_every_bad_field_is_named(scene, index):
    cases = _bad_requests(scene)
    assert len(cases) == 32
    label, mutate, text = cases[index]
    req = good_request(scene)
    mutate(req)
    with pytest.raises(ValueError) as err:
        problem(req)
    assert str(err.value).startswith(text), (label, str(err.value))
    # The same conversion succeeds for an untouched request afterwards.
    assert problem(good_request(scene)).method == "ce"


def test_empty_mesh_and_mouth_use_the_latest_or_are_invalid(scene):
    req = good_request(scene)
    req.food = FoodGeometry()
    req.mouth = MouthState()
    with pytest.raises(ValueError, match=r"^food: .*no /food_geometry.*; mouth: .*no /mouth_state"):
        problem(req)
    latest_food = request.LatestFood.from_msg(conv.food_to_msg(scene.food, scene.T_fork_food))
    with pytest.raises(ValueError, match=r"^mouth: "):
        problem(req, latest_food=latest_food)
    t_bm = transform([0, 0, 1], 15.0, [0.55, 0.05, 0.45]) @ scene.T_base_mouth
    latest_mouth = conv.mouth_to_msg(MouthModel(0.05, 0.04, 0.06), t_bm)
    prob = problem(req, latest_food=latest_food, latest_mouth=latest_mouth)
    assert (prob.food_source, prob.mouth_source) == ("/food_geometry", "/mouth_state")
    np.testing.assert_allclose(prob.scene.T_base_mouth, t_bm, atol=1e-12)
    assert prob.scene.mouth.width == 0.05
    latest_mouth.detected = False
    with pytest.raises(ValueError, match=r"^mouth \(latest /mouth_state\): mouth.detected"):
        problem(req, latest_food=latest_food, latest_mouth=latest_mouth)
    broken = conv.food_to_msg(scene.food, scene.T_fork_food)
    broken.mesh.triangles = list(broken.mesh.triangles)[:-2]
    with pytest.raises(ValueError, match=r"^food \(latest /food_geometry\): food.mesh: mesh is not watertight"):
        problem(req, latest_food=request.LatestFood.from_msg(broken), latest_mouth=latest_mouth)


# ----------------------------------------------------------------------------- markers
class _Check:
    def __init__(self, ok):
        self.ok = ok


class _GoalSet:
    def __init__(self, medoids, oks):
        self.medoids = medoids
        self.checks = [_Check(o) for o in oks]


def test_markers_show_path_goals_and_mouth(scene):
    poses = np.stack([transform([0, 1, 0], 0.0, [0.0, 0.0, z]) for z in (0.2, 0.1, -0.02)])
    plan = Plan("ce", poses, scene.base_forktip(poses), np.zeros((3, 7)), np.arange(3.0), 0.1, 0.9, 0.2, 0.3, 1.0)
    result = PlanResult(Status.SUCCESS, "", plan, [plan], {}, _GoalSet(poses, [True, False, True]))
    out = markers.plan_markers(scene, result).markers
    assert out[0].action == Marker.DELETEALL
    by_ns = {m.ns: m for m in out[1:]}
    assert {"food_path", "fork_path", "alternatives", "goal_medoids", "food_at_goal", "mouth", "mouth_opening",
            "mouth_axis"} <= set(by_ns)
    assert all(m.header.frame_id == "base" for m in out)
    path = by_ns["food_path"]
    assert path.type == Marker.LINE_STRIP and len(path.points) == 3
    end = np.array([path.points[-1].x, path.points[-1].y, path.points[-1].z])
    np.testing.assert_allclose(end, (scene.T_base_mouth @ poses[-1])[:3, 3], atol=1e-12)
    med = by_ns["goal_medoids"]
    assert med.type == Marker.SPHERE_LIST and len(med.points) == 3
    assert [c.r > c.g for c in med.colors] == [False, True, False]  # rejected medoid in red
    mouth = by_ns["mouth"]
    assert mouth.type == Marker.CYLINDER
    assert (mouth.scale.x, mouth.scale.y, mouth.scale.z) == (scene.mouth.width, scene.mouth.height,
                                                              scene.mouth.depth)
    centre = np.array([mouth.pose.position.x, mouth.pose.position.y, mouth.pose.position.z])
    np.testing.assert_allclose(centre, (scene.T_base_mouth @ [0, 0, -scene.mouth.depth / 2, 1])[:3], atol=1e-12)
    tri = by_ns["food_at_goal"]
    assert tri.type == Marker.TRIANGLE_LIST and len(tri.points) == 3 * len(scene.food.faces)
    # A failed result still shows the mouth.
    failed = markers.plan_markers(scene, PlanResult(Status.NO_FEASIBLE_GOALS, "none")).markers
    assert {m.ns for m in failed[1:]} == {"mouth", "mouth_opening", "mouth_axis"}


def test_bite_plan_message_types():
    assert isinstance(conv.plan_to_msg(Plan("ce", np.zeros((0, 4, 4)), np.zeros((0, 4, 4)), np.zeros((0, 7)),
                                            np.zeros(0), 0, 0, 0, 0, 0)), BitePlan)


# The fast builders stay because they halve the response build (bench_service); these tests
# hold them to the plain constructors.
def test_fast_message_builders_equal_the_plain_ones():
    from rclpy.serialization import deserialize_message, serialize_message

    assert builders.FAST_MESSAGES  # the generated classes are the ones the fast path expects
    assert builders.pose_msgs is builders._pose_msgs_fast and builders.bite_plan is builders._bite_plan_fast
    rng = np.random.default_rng(4)
    pos, quat = rng.normal(size=(20, 3)).tolist(), rng.normal(size=(20, 4)).tolist()
    q, t = rng.normal(size=(20, 7)).tolist(), np.sort(rng.uniform(0, 30, 20)).tolist() + [2.9999999999]
    fast, plain = builders._pose_msgs_fast(pos, quat), builders._pose_msgs(pos, quat)
    assert fast == plain
    fast_t, plain_t = builders._traj_points_fast(q + [q[0]], t), builders._traj_points(q + [q[0]], t)
    assert fast_t == plain_t
    plan = BitePlan(food_poses=fast)
    plan.joint_trajectory.points = fast_t
    assert deserialize_message(serialize_message(plan), BitePlan) == BitePlan(
        food_poses=plain, joint_trajectory=plan.joint_trajectory.__class__(points=plain_t))


def test_fast_bite_plan_shell_equals_the_plain_one():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message

    poses = builders._pose_msgs([[0.1, 0.2, 0.3]] * 3, [[0.0, 0.0, 0.0, 1.0]] * 3)
    points = builders._traj_points([[0.1] * 7] * 2, [0.0, 1.5])
    values = (0.04, 0.9, 0.31, 1.8, 0.07, 0.002, 0.45)
    for stamp in (None, Time(sec=12, nanosec=345)):
        fast = builders._bite_plan_fast("comfort", poses[:2], poses[2:], points, values, stamp)
        plain = builders._bite_plan("comfort", poses[:2], poses[2:], points, values, stamp)
        assert fast == plain
        assert deserialize_message(serialize_message(fast), BitePlan) == plain
        assert fast.header.frame_id == fast.joint_trajectory.header.frame_id == "base"
        assert list(fast.joint_trajectory.joint_names) == [f"panda_joint{i}" for i in range(1, 8)]



def test_mouth_age_by_stamp_or_receipt():
    from builtin_interfaces.msg import Time

    now_ns = 1_000 * 10**9
    # Stamped: the stamp decides, whatever the receipt time.
    age, basis = request.message_age(Time(sec=998, nanosec=500_000_000), now_ns, received=50.0, now=50.0)
    assert age == pytest.approx(1.5) and basis == "header.stamp"
    # Unstamped: time since it was received.
    age, basis = request.message_age(Time(), now_ns, received=48.0, now=50.25)
    assert age == pytest.approx(2.25) and "received" in basis
    assert request.mouth_age_error(Time(sec=999, nanosec=600_000_000), now_ns, 0.0, 0.0, 1.0) is None
    stale = request.mouth_age_error(Time(sec=997), now_ns, 0.0, 0.0, 1.0)
    assert stale.startswith("mouth (latest /mouth_state): 3.00 s old by its header.stamp")
    assert "mouth_max_age 1 s" in stale
    future = request.mouth_age_error(Time(sec=1_005), now_ns, 0.0, 0.0, 1.0)
    assert "5.00 s in the future" in future
    assert request.mouth_age_error(Time(sec=1), now_ns, 0.0, 0.0, 0.0) is None  # 0 = no limit
    assert request.mouth_age_error(Time(), now_ns, 10.0, 12.5, 2.0).startswith(
        "mouth (latest /mouth_state): 2.50 s old by its time since it was received")
