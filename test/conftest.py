"""Suite-wide settings: every process that may start rclpy stays on loopback, in a domain
of this test process's own.

``gnc-replay play`` and ``node`` use the ``ROS_DOMAIN_ID`` of their environment (0 when it
is unset, as ROS tools do): the suite reserves a free private id for the whole session and
exports it, so that neither an in-process ``cli.main(["play", ...])`` nor a CLI subprocess
ever sends traffic on domain 0 (or on a developer's own domain).
"""

from __future__ import annotations

import os

from gnc_replay.rosenv import reserve_domain_id

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("GNC_REPLAY_NETWORK", "0")
#: The session's private domain (held until the test process exits).
SESSION_DOMAIN_ID = reserve_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(SESSION_DOMAIN_ID)
