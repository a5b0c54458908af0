"""Shared pytest setup for every suite (package test/ folders and tests/).

Every test run gets its own ROS_DOMAIN_ID (derived from the pytest process id, range
1-101 so the DDS ports stay below the ephemeral range) and DDS discovery stays on
loopback; child processes inherit both.
"""

import os

if "BITE_TRANSFER_TEST_DOMAIN" not in os.environ:
    os.environ["BITE_TRANSFER_TEST_DOMAIN"] = str(1 + os.getpid() % 100)
os.environ["ROS_DOMAIN_ID"] = os.environ["BITE_TRANSFER_TEST_DOMAIN"]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")
