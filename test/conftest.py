"""Suite-wide settings: every process that may start rclpy stays on loopback."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("GNC_REPLAY_NETWORK", "0")
