"""The ops dashboard: a page on 127.0.0.1 fed by the graph's topics (see :mod:`.node`).

The names below are imported when first used, so that running a module of this package
as a script (``python -m gnc_replay.nodes.dashboard.bagfeed``, the dashboard's bag reader)
does not load ROS.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "CLOCK_QOS": "node",
    "LATCHED_QOS": "node",
    "DashboardNode": "node",
    "main": "node",
    "DashboardModel": "model",
    "level_of": "model",
    "STATIC_DIR": "server",
}

__all__ = [
    "CLOCK_QOS",
    "LATCHED_QOS",
    "STATIC_DIR",
    "DashboardModel",
    "DashboardNode",
    "level_of",
    "main",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
