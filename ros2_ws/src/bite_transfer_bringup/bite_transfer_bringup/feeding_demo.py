"""The feeding demo: the whole graph feeds a simulated person (``bite-transfer demo``, ``make demo``).

It brings up the feeding graph (config/feeding_graph.yaml: fake_hardware, food_perception,
mouth_tracker, planner, trajectory_follower, admittance_controller, ft_compensator, watchdog,
feeding_coordinator) as separate processes, sends one /feed goal, prints every stage as the
coordinator reports it, and writes to the output folder:

* ``summary.json``: status, wall time, initial and remaining volume (perceived, and the fake
  hardware's truth) [m^3], and per bite the volumes before and after, the plan's costs and
  timings, the planning time, peak and mean contact force, the stage durations;
* ``bite_<i>.png``: the planned and the executed fork paths in the scene;
* ``force.png``: the contact force over the run with the dead band and the hard limit;
* ``frame_<k>_<stage>.png``: camera frames with the tracked mouth and the perceived food;
* ``logs/``: every node's log.

Then it stops the graph (no process left).  Exit status 0 when the goal SUCCEEDED, 1 otherwise.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np
from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_bringup import demo_pictures as pics
from bite_transfer_bringup.demo_record import DEAD_BAND, HARD_LIMIT, DemoWatcher, stage_windows, summary
from bite_transfer_bringup.waiting import wait

FRAME_STAGES = ("perceive", "execute", "bite")  # a camera frame at the first entry of these (per bite)


def say(text: str) -> None:
    print(text, flush=True)


def run_demo(out: str, overrides: dict, max_bites: int, method: str, graph_file: str | None = None,
             timeout: float = 900.0, options: dict | None = None) -> dict:
    """Bring the graph up, feed, write the outputs; the summary dict."""
    import rclpy
    from bite_transfer_msgs.action import Feed
    from rclpy.action import ActionClient

    from bite_transfer_bringup.graph import default_graph_path, parse_graph
    from bite_transfer_bringup.supervisor import Graph, format_states

    os.makedirs(out, exist_ok=True)
    log_dir = os.path.join(out, "logs")
    t_start = time.monotonic()
    # (the web app stays out: the demo's figures are the graph's, measured as before it existed)
    names = {n.name for n in parse_graph(graph_file or default_graph_path()).nodes}
    graph = Graph(graph_file, exclude=[n for n in ("web_app",) if n in names], overrides=overrides, log_dir=log_dir)
    say(f"== bringing up the feeding graph ({len(graph.spec.nodes)} nodes; logs in {log_dir})")
    rclpy.init()
    watcher = None
    try:
        graph.start()
        graph.wait_ready()
        say(format_states(graph.states()))
        watcher = DemoWatcher(rclpy)
        client = ActionClient(watcher.node, Feed, "/feed")
        if not client.wait_for_server(timeout_sec=30.0):
            raise RuntimeError("no /feed server (feeding_coordinator)")
        time.sleep(1.0)  # (its answers need its writers matched too: control_graph.wait_ready)
        frames: list[tuple[dict, str]] = []
        grabbed = set()
        pending = []

        def on_feedback(msg) -> None:
            f = msg.feedback
            watcher.stage(f.stage, f.bite_index, f.detail)
            say(f"{time.monotonic() - t_start:7.1f} s  bite {f.bite_index}  {f.stage:9s} {f.detail}"
                f"  (food {f.remaining_volume * 1e6:.2f} cm^3, force {f.force:.2f} N)")
            key = (f.stage, f.bite_index)
            if f.stage in FRAME_STAGES and key not in grabbed:
                grabbed.add(key)
                pending.append(key)
        say(f"== /feed: max_bites {max_bites or 'default'}, method {method or 'default'}")
        goal = Feed.Goal(max_bites=max_bites, method=method)
        sent = watcher.on_executor(lambda: client.send_goal_async(goal, feedback_callback=on_feedback))
        handle = wait(sent, 30.0, "the /feed goal's answer")
        if not handle.accepted:
            raise RuntimeError("/feed refused the goal")
        result_future = watcher.on_executor(handle.get_result_async)
        deadline = time.monotonic() + timeout
        while not result_future.done():
            if time.monotonic() > deadline:
                wait(watcher.on_executor(handle.cancel_goal_async), 10.0, "the cancel")
                raise RuntimeError(f"/feed did not end within {timeout:g} s (canceled)")
            dead = graph.first_dead()
            if dead:
                raise RuntimeError(f"node {dead} died during the feeding (its log: {log_dir}/{dead}.log)")
            while pending:
                stage, index = pending.pop(0)
                delay = 1.0 if stage == "execute" else 0.0  # (the fork on its way)
                time.sleep(delay)
                frame = watcher.grab_frame()
                if frame is not None:
                    frames.append((frame, f"bite {index}, {stage}"))
            time.sleep(0.05)
        result = result_future.result().result
        t_end = time.monotonic()
        say(f"== /feed ended: {['SUCCEEDED', 'ABORTED', 'CANCELED', 'INVALID'][result.status]}: {result.message}")
        data = summary(result, watcher, t_start, t_end, options or {})
        write_outputs(out, data, result, watcher, frames, t_start, t_end)
        return data
    finally:
        if watcher is not None:
            watcher.close()
        try_shutdown()
        codes = graph.stop()
        say(f"== the graph stopped: {', '.join(f'{n} {c}' for n, c in codes.items())}")


def write_outputs(out: str, data: dict, result, watcher: DemoWatcher, frames, t_start: float, t_end: float) -> None:
    windows = stage_windows(watcher.stages, t_end)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(data, f, indent=2, default=lambda x: None if isinstance(x, float) and math.isnan(x) else str(x))
    forces = np.array(watcher.window(watcher.forces, t_start, t_end), float).reshape(-1, 4)
    pics.force_png(os.path.join(out, "force.png"), forces, windows, t_start, DEAD_BAND, HARD_LIMIT)
    for r in result.records:
        spans = [(a, b) for i, s, a, b in windows if i == r.index and s in ("execute", "bite", "back_out")]
        executed = np.zeros((0, 3))
        if spans:
            rows = watcher.window(watcher.poses, spans[0][0], spans[-1][1])
            executed = np.array([p[:3] for _, p in rows], float).reshape(-1, 3)
        mouth = mouth_at(watcher, spans[0][0] if spans else t_end)
        food = food_before(watcher, spans[0][0] if spans else t_end)
        if mouth is not None and len(r.plan.fork_poses):
            pics.bite_png(os.path.join(out, f"bite_{r.index}.png"), r, mouth, executed, food)
    for k, (frame, caption) in enumerate(frames):
        name = caption.replace(", ", "_").replace(" ", "")
        pics.frame_png(os.path.join(out, f"frame_{k}_{name}.png"), frame, caption)
    say(f"== wrote {out}/summary.json, force.png, {len(result.records)} bite picture(s), {len(frames)} frame(s)")


def mouth_at(watcher: DemoWatcher, t: float):
    rows = [m for a, m in watcher.window(watcher.mouths, t - 30.0, t) if m.detected]
    return rows[-1] if rows else None


def food_before(watcher: DemoWatcher, t: float):
    rows = watcher.window(watcher.perceived, 0.0, t)
    return rows[-1][1] if rows else None


def print_summary(data: dict) -> None:
    say("\n== summary")
    say(f"status {data['status']}: {data['message']}; wall time {data['wall_time']:.1f} s")
    say(f"food perceived {data['initial_volume'] * 1e6:.2f} -> {data['remaining_volume'] * 1e6:.2f} cm^3; "
        f"truth {data['true_initial_volume'] * 1e6:.2f} -> {data['true_remaining_volume'] * 1e6:.2f} cm^3")
    say(f"{'bite':>4s} {'outcome':>8s} {'before':>7s} {'after':>7s} {'J_C':>6s} {'J_E':>6s} {'plan [s]':>8s} "
        f"{'peak F':>7s} {'mean F':>7s} {'exec [s]':>8s}")
    for b in data["bites"]:
        say(f"{b['index']:4d} {b['outcome']:>8s} {b['volume_before'] * 1e6:7.2f} {b['volume_after'] * 1e6:7.2f} "
            f"{b['plan']['comfort']:6.3f} {b['plan']['efficiency']:6.3f} {b['planning_time']:8.2f} "
            f"{b['peak_force']:7.2f} {b['mean_force']:7.2f} {b['durations']['execute']:8.1f}")
    sys.stdout.flush()
