"""The web_app node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

Where the page is served (host, port, an optional access token), what it does when the browser
that started a feed goes away, how often it updates, and the figures it draws (the admittance's
dead band and the follower's hard limit, the camera's extrinsics to draw the mouth and the food).
``config/web_app.yaml`` (:func:`config_yaml`) comes from SCHEMA.
"""

from __future__ import annotations

import ipaddress

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text
from bite_transfer_perception.camera_extrinsics import EXTRINSICS

NODE_NAME = "web_app"
MAX_TOKEN = 256  # characters


def loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address or name (only this machine reaches the page)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host(value: str) -> str | None:
    if not value or len(value) > 255 or any(c.isspace() for c in value):
        return f"host: an address or name to bind, got {value!r}"
    return None


def _token(value: str) -> str | None:
    if len(value) > MAX_TOKEN or not value.isprintable() or any(c.isspace() for c in value):
        return f"token: at most {MAX_TOKEN} printable characters without spaces"
    return None


def _service(value: str) -> str | None:
    if value and not (value.startswith("/") and len(value) <= 255 and all(c.isalnum() or c in "/_" for c in value)):
        return f"food_service: an absolute service name or empty, got {value!r}"
    return None


SCHEMA: tuple[ParamDef, ...] = unique((
    ParamDef("host", "str", "127.0.0.1", "address to serve the page on (beyond loopback is the user's explicit "
             "choice: then set a token)", read_only=True, constraint="an address or name", validator=_host),
    ParamDef("port", "int", 8080, "TCP port of the page (0: any free port, logged)", range=Range(0, 65535),
             read_only=True),
    ParamDef("token", "str", "", "access token the page must give (?token=T); empty: none", read_only=True,
             constraint=f"at most {MAX_TOKEN} printable characters, no spaces", validator=_token),
    ParamDef("stop_on_disconnect", "bool", True, "when the page that started a feed disconnects mid-feed: the "
             "e-stop and a cancel"),
    ParamDef("disconnect_timeout", "float", 2.0, "a page whose browser does not answer the server's WebSocket ping "
             "(every 0.5 s) this long counts as gone, as if it had closed its socket (a phone off the network closes "
             "nothing): with stop_on_disconnect, the feed it started stops", "s", range=Range(0.5, 30.0)),
    ParamDef("food_service", "str", "/sim/set_food", "SetFood service that puts the food the page chooses on the "
             "fork (fake_hardware's); empty: none (a real arm: the page feeds what is on the fork)", read_only=True,
             constraint="a service name or empty", validator=_service),
    ParamDef("server_priority", "int", 0, "the server's thread (it reads every command, STOP among them) under "
             "SCHED_FIFO at this priority, as a driver's thread: above the graph's loops and sensors, a STOP is read "
             "while they take the cores (needs CAP_SYS_NICE, else nice -5 or the normal policy; 0: the node's own "
             "policy)", range=Range(0, 99), read_only=True),
    ParamDef("update_rate", "float", 10.0, "state updates sent to each page", "Hz", range=Range(1.0, 50.0)),
    ParamDef("camera_rate", "float", 5.0, "camera frames sent to each page at most", "Hz", range=Range(0.5, 30.0)),
    ParamDef("jpeg_quality", "int", 80, "JPEG quality of the camera frames", range=Range(10, 100)),
    ParamDef("force_window", "float", 10.0, "time span of the force plot", "s", range=Range(1.0, 60.0),
             read_only=True),
    ParamDef("dead_band", "float", 0.25, "the admittance's F_th drawn on the force plot", "N", range=Range(0.0, 20.0)),
    ParamDef("hard_limit", "float", 3.0, "the follower's max_force drawn on the force plot", "N",
             range=Range(0.0, 50.0, "(]")),
    *EXTRINSICS,
))

CONFIG_HEADER = """\
Parameters of bite_transfer_bringup/web_app: the defaults.
  bite-transfer run bite_transfer_bringup web_app --ros-args --params-file config/web_app.yaml
Generated from bite_transfer_bringup/web_app_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_bringup.nodes.web_app --print-config > config/web_app.yaml
"""


def config_yaml() -> str:
    """config/web_app.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
