"""The ops dashboard: a page on 127.0.0.1 fed by the graph's topics (see :mod:`.node`)."""

from __future__ import annotations

from gnc_replay.nodes.dashboard.model import DashboardModel, level_of
from gnc_replay.nodes.dashboard.node import CLOCK_QOS, LATCHED_QOS, DashboardNode, main
from gnc_replay.nodes.dashboard.server import STATIC_DIR

__all__ = [
    "CLOCK_QOS",
    "LATCHED_QOS",
    "STATIC_DIR",
    "DashboardModel",
    "DashboardNode",
    "level_of",
    "main",
]
