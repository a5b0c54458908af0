"""fake_hardware: a simulated Franka Panda with fork, ATI F/T sensor, RGB-D camera and a person
who bites, on the topics the real drivers use (ARCHITECTURE.md "Node graph").

    bite-transfer run bite_transfer_control fake_hardware [--ros-args --params-file config/fake_hardware.yaml]
    python -m bite_transfer_control.nodes.fake_hardware --print-config   # the default parameters

In: /cmd_twist (geometry_msgs/TwistStamped, fork_tip twist in base).  Out: /joint_states,
/ee_pose, /ft_sensor/raw, /camera/{color,depth}/image_raw, /camera/camera_info, the ground
truth /sim/mouth_state, /sim/food_geometry (latched), /sim/bite, /diagnostics (counters of
dropped commands, overruns, contacts), and /clock under use_sim_time.  Services: /sim/reset
(std_srvs/Trigger), /sim/set_food (SetFood), /sim/set_person (SetPerson).  Parameters:
fake_hardware_params.SCHEMA; the fault_* ones inject faults at run time.

The physics runs in its own thread (sim/loop.py owns the PyBullet client), the camera renders
in a child process (ros/camera_publisher.py: sim/scene_render.py renders); this node
only converts messages and parameters.
"""

from __future__ import annotations

import time

import numpy as np
from bite_transfer_core.geometry.foods import FOOD_TYPES, make_food
from bite_transfer_core.parameters import check
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6
from bite_transfer_core.ros.main import run_node
from bite_transfer_core.ros.qos import command
from bite_transfer_core.transforms import pose_to_matrix
from bite_transfer_msgs.srv import SetFood, SetPerson
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from std_srvs.srv import Trigger

from bite_transfer_control import fake_hardware_params as fp
from bite_transfer_control.ros.camera_publisher import CameraProcess
from bite_transfer_control.ros.fake_hardware_io import FakeHardwarePublishers, food_msg
from bite_transfer_control.sim.loop import SimLoop
from bite_transfer_control.sim.world import SimWorld

WARN_PERIOD = 2.0  # [s] dropped-command warnings at most this often


def _pose(msg) -> tuple[list, list]:
    return ([msg.position.x, msg.position.y, msg.position.z],
            [msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w])


class FakeHardware(Node):
    def __init__(self, **kwargs):
        super().__init__(fp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, fp.SCHEMA)  # ValueError: the reason
        use_sim_time = self.get_parameter("use_sim_time").value
        self.config = fp.build(values, use_sim_time)
        self.add_on_set_parameters_callback(
            ros_params.on_set_callback(self, fp.SCHEMA, lambda v: fp.build(v, use_sim_time)))
        self.add_post_set_parameters_callback(self._apply_parameters)
        food = make_food(values["food_type"], scale=values["food_scale"])
        t_fork_food = pose_to_matrix(np.asarray(values["food_position_on_fork"]),
                                     np.asarray(values["food_orientation_on_fork"]))
        cfg = self.config
        self.out = FakeHardwarePublishers(self, cfg)
        self.camera = None
        if cfg.rates.camera > 0:
            self.camera = CameraProcess(cfg.camera, on_error=self.get_logger().error,
                                        priority=values["camera_priority"])
            self.out.camera_process = self.camera
            self.camera.start()
        self.loop = SimLoop(lambda: SimWorld(cfg.world, food, t_fork_food, cfg.person, q0=cfg.home, seed=cfg.seed),
                            cfg.rates, self.out, seed=cfg.seed,
                            camera_ready=self.camera.ready if self.camera else None,
                            closed=lambda: not self.context.ok(), on_error=self.get_logger().error)
        self.context.on_shutdown(self._request_stop)
        self.loop.set_faults(cfg.faults)
        self._last_warn = -1e9
        self.create_subscription(TwistStamped, "/cmd_twist", self._on_twist, command(10), raw=True)
        # one executor thread: rclpy's MultiThreadedExecutor holds the GIL so much that the physics
        # thread lagged (4-6 overruns of 50 ms in 3 s, a third of /cmd_twist lost); the services
        # wait at most a step or two for the physics thread
        self.create_service(Trigger, "/sim/reset", self._on_reset)
        self.create_service(SetFood, "/sim/set_food", self._on_set_food)
        self.create_service(SetPerson, "/sim/set_person", self._on_set_person)
        self.loop.start()
        r = cfg.rates
        self.get_logger().info(
            f"simulating at {r.physics:g} Hz (real time x{r.real_time_factor:g}"
            f"{', sim time' if r.use_sim_time else ''}): "
            f"F/T {r.ft:g} Hz, joints {r.state:g} Hz, camera {cfg.camera.width}x{cfg.camera.height} at "
            f"{r.camera:g} Hz; a {food.food_type} of {food.volume * 1e6:.1f} cm^3 on the fork")

    # --- in -----------------------------------------------------------------------------
    def _on_twist(self, data: bytes) -> None:
        """A /cmd_twist's bytes (core ros/cdr.py: no message object at 500 Hz)."""
        try:
            sec, nsec, frame_id, twist = decode_stamped6(data)
        except ValueError as exc:
            reason = f"undecodable: {exc}"
        else:
            reason = self.loop.command(twist, sec + nsec * 1e-9, frame_id)
        now = self.loop.now
        if reason is not None and now - self._last_warn > WARN_PERIOD:
            self._last_warn = now
            self.get_logger().warning(f"/cmd_twist dropped: {reason} (the arm does not obey it)")

    def _apply_parameters(self, params) -> None:
        names = {p.name for p in params}
        values = ros_params.current_values(self, fp.SCHEMA)
        if names & set(fp.FAULT_NAMES):
            self.loop.set_faults(fp.faults(values))
            self.out.faults_set(time.time(), sorted(names & set(fp.FAULT_NAMES)))
        if names & set(fp.WORLD_NAMES):
            world_params = fp.world_params(values)
            self.loop.call(lambda w: w.with_params(**world_params.__dict__))
        if names & set(fp.PERSON_NAMES):
            person = fp.person(values)
            self.loop.call(lambda w: w.set_person(person))

    # --- services -----------------------------------------------------------------------
    def _on_reset(self, _request, response: Trigger.Response) -> Trigger.Response:
        try:
            self.loop.call(lambda w: (w.reset(), self.out.food(self.loop.now, w)))
            response.success, response.message = True, "the arm is home, the food whole again"
        except (RuntimeError, TimeoutError) as exc:
            response.success, response.message = False, str(exc)
        return response

    def _on_set_food(self, request: SetFood.Request, response: SetFood.Response) -> SetFood.Response:
        scale = [request.scale.x, request.scale.y, request.scale.z]
        scale = [1.0, 1.0, 1.0] if not any(scale) else scale
        position, orientation = _pose(request.pose_on_fork)
        reason = (None if request.food_type in FOOD_TYPES else
                  f"food_type: unknown '{request.food_type}', expected one of {', '.join(FOOD_TYPES)}")
        reason = reason or check(fp.SCHEMA, "food_scale", scale) or \
            check(fp.SCHEMA, "food_position_on_fork", position) or \
            check(fp.SCHEMA, "food_orientation_on_fork", orientation)
        if reason:
            response.status, response.message = SetFood.Response.INVALID_REQUEST, reason
            return response
        food = make_food(request.food_type, scale=scale)
        t = pose_to_matrix(np.asarray(position), np.asarray(orientation) / np.linalg.norm(orientation))

        def set_food(w):
            w.set_food(food, t)
            self.out.food(self.loop.now, w)
            return food_msg(w, self.loop.now)

        try:
            response.food = self.loop.call(set_food)
            response.status, response.message = SetFood.Response.SUCCESS, \
                f"a {food.food_type} of {food.volume * 1e6:.2f} cm^3 on the fork"
        except (RuntimeError, TimeoutError, ValueError) as exc:
            response.status, response.message = SetFood.Response.INVALID_REQUEST, str(exc)
        return response

    def _on_set_person(self, request: SetPerson.Request, response: SetPerson.Response) -> SetPerson.Response:
        position, orientation = _pose(request.mouth_pose)
        a = request.motion_amplitude
        values = {"mouth_position": position, "mouth_orientation": orientation, "mouth_width": request.width,
                  "mouth_height": request.height, "mouth_depth": request.depth,
                  "head_motion_amplitude": [a.x, a.y, a.z], "head_motion_period": request.motion_period}
        reason = next((r for r in (check(fp.SCHEMA, k, v) for k, v in values.items()) if r), None)
        if reason:
            response.status, response.message = SetPerson.Response.INVALID_REQUEST, reason
            return response
        person = fp.person(values)
        try:
            self.loop.call(lambda w: w.set_person(person))
            response.status, response.message = SetPerson.Response.SUCCESS, "the person is set"
        except (RuntimeError, TimeoutError, ValueError) as exc:
            response.status, response.message = SetPerson.Response.INVALID_REQUEST, str(exc)
        return response

    def _request_stop(self) -> None:
        self.loop.request_stop()
        if self.camera is not None:
            self.camera.request_stop()

    def destroy_node(self) -> None:
        self.loop.stop()
        if self.camera is not None:
            self.camera.stop()
        self.out.outbox.close()  # what the loop posted last (e.g. the final food geometry) goes out first
        super().destroy_node()


def main(args=None) -> None:
    # rclpy's SingleThreadedExecutor, not the EventsExecutor of the control nodes: with the EventsExecutor
    # spinning, the physics thread's publish of /ft_sensor/raw stalled for over 100 ms inside rclpy
    # (faulthandler dumps; not steal time, not the shared-memory transport) in each of three demo runs,
    # a fourth had a 0.33 s F/T gap (watchdog FT_STALE); on this executor: no stall dump, no FT_STALE
    # in three runs (2026-12-17, 2 cores).
    run_node(FakeHardware, fp.NODE_NAME, fp.config_yaml, args)


if __name__ == "__main__":
    main()
