"""A peer process for tests/test_multiprocess.py: written inside the test suite, not a project node.

Publishes a FoodGeometry on /peer/food_geometry (transient local), serves /peer/plan_bite
(PlanBite: answers with a plan derived from the request) and /peer/execute_bite (ExecuteBite:
streams feedback, then succeeds; rejects an empty plan with INVALID).
Prints READY once everything is up.
"""

import sys

import rclpy
from bite_transfer_core.ros.main import try_shutdown
from bite_transfer_msgs.action import ExecuteBite
from bite_transfer_msgs.msg import BitePlan, FoodGeometry
from bite_transfer_msgs.srv import PlanBite
from geometry_msgs.msg import Pose
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


class Peer(Node):
    def __init__(self):
        super().__init__("interface_peer")
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(FoodGeometry, "/peer/food_geometry", latched)
        food = FoodGeometry(food_type="carrot", volume=1.5e-5, mass=0.016)
        food.header.frame_id = "fork_tip"
        food.extents.x, food.extents.y, food.extents.z = 0.018, 0.018, 0.06
        self.pub.publish(food)
        group = ReentrantCallbackGroup()
        self.srv = self.create_service(PlanBite, "/peer/plan_bite", self.on_plan, callback_group=group)
        self.act = ActionServer(self, ExecuteBite, "/peer/execute_bite", self.on_execute,
                                callback_group=group)

    def on_plan(self, request, response):
        if request.method not in ("ce", "comfort", "efficiency", "distance", "fixed"):
            response.status = PlanBite.Response.INVALID_REQUEST
            response.message = f"method: unknown '{request.method}'"
            return response
        plan = BitePlan(method=request.method)
        plan.header.frame_id = "base"
        pose = Pose()
        pose.position.z = -0.01 * float(request.seed)
        plan.food_poses = [Pose(), pose]
        plan.efficiency_cost = request.food.volume * 1e4
        response.status = PlanBite.Response.SUCCESS
        response.message = f"planned for {request.food.food_type}"
        response.plan = plan
        return response

    def on_execute(self, goal_handle):
        n = len(goal_handle.request.plan.food_poses)
        result = ExecuteBite.Result()
        if n == 0:
            goal_handle.abort()
            result.status = ExecuteBite.Result.INVALID
            result.message = "plan has no waypoints"
            return result
        for i in range(n):
            fb = ExecuteBite.Feedback(progress=(i + 1) / n, distance_to_goal=0.1 * (n - i - 1), force=0.5)
            goal_handle.publish_feedback(fb)
        goal_handle.succeed()
        result.status = ExecuteBite.Result.SUCCEEDED
        result.message = f"followed {n} waypoints"
        return result


def main():
    rclpy.init()
    node = Peer()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    print("READY", flush=True)
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
