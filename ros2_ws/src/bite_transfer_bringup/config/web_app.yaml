# Parameters of bite_transfer_bringup/web_app: the defaults.
#   bite-transfer run bite_transfer_bringup web_app --ros-args --params-file config/web_app.yaml
# Generated from bite_transfer_bringup/web_app_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_bringup.nodes.web_app --print-config > config/web_app.yaml
web_app:
  ros__parameters:
    # address to serve the page on (beyond loopback is the user's explicit choice: then set a token); an address or name; read-only (set at start)
    host: "127.0.0.1"
    # TCP port of the page (0: any free port, logged); in [0, 65535]; read-only (set at start)
    port: 8080
    # access token the page must give (?token=T); empty: none; at most 256 printable characters, no spaces; read-only (set at start)
    token: ""
    # when the page that started a feed disconnects mid-feed: the e-stop and a cancel
    stop_on_disconnect: true
    # a page whose browser does not answer the server's WebSocket ping (every 0.5 s) this long counts as gone, as if it had closed its socket (a phone off the network closes nothing): with stop_on_disconnect, the feed it started stops [s]; in [0.5, 30]
    disconnect_timeout: 2.0
    # SetFood service that puts the food the page chooses on the fork (fake_hardware's); empty: none (a real arm: the page feeds what is on the fork); a service name or empty; read-only (set at start)
    food_service: "/sim/set_food"
    # the server's thread (it reads every command, STOP among them) under SCHED_FIFO at this priority, as a driver's thread: above the graph's loops and sensors, a STOP is read while they take the cores (needs CAP_SYS_NICE, else nice -5 or the normal policy; 0: the node's own policy); in [0, 99]; read-only (set at start)
    server_priority: 0
    # state updates sent to each page [Hz]; in [1, 50]
    update_rate: 10.0
    # camera frames sent to each page at most [Hz]; in [0.5, 30]
    camera_rate: 5.0
    # JPEG quality of the camera frames; in [10, 100]
    jpeg_quality: 80
    # time span of the force plot [s]; in [1, 60]; read-only (set at start)
    force_window: 10.0
    # the admittance's F_th drawn on the force plot [N]; in [0, 20]
    dead_band: 0.25
    # the follower's max_force drawn on the force plot [N]; in (0, 50]
    hard_limit: 3.0
    # the camera's optical frame origin in base [m]; every value in [-5, 5]; 3 values
    camera_position: [0.1, -0.36, 0.6]
    # the camera's optical frame (+z forward, +y down) in base, quaternion (x, y, z, w); 4 values; unit norm (within 0.001)
    camera_orientation: [-0.659013536, 0.31673828, -0.295515377, 0.614856636]
