"""Live-style ops dashboard: a page on 127.0.0.1 fed by the graph's topics.

The node subscribes to the topic contract (README "Topics"), keeps a bounded history and
serves a self-contained page (every asset in ``nodes/static/``, nothing fetched from the
network) that updates live over server-sent events:

* sim time, the player's state and replay controls (pause / resume / rate / seek, calling
  the player's ``~/pause``, ``~/resume``, ``~/set_rate``, ``~/seek`` services);
* a suspend timeline: SRU star-ID state, EKF mode, AACS phase;
* attitude error and 1σ (mrad): the EKF estimate and the back-corrected history, against
  ``/truth/attitude`` when a bag carries truth (``core.frames.attitude_error``);
* the reacquisition table with the fitted parameters and the magnetometer-equivalent
  field error (|θ| · B: 0.5 mrad at 20,000 nT ≈ 10 nT, Burk §II);
* ΔV per event with RA/Dec and σ; ``/diagnostics`` as a status list;
* limit lines and alarm colours for configurable thresholds.

Cost on the graph: a ROS callback only copies a few fields into a list under a lock; the
matching against truth, decimation, JSON encoding and HTTP all run on two background
threads, and updates go to the page in batches at most every ``update_period_s``
(wall clock). A client that joins late receives the history so far as one snapshot.

HTTP endpoints (all on ``host:port``):

* ``GET /`` the page; ``GET /static/<file>`` its assets;
* ``GET /events`` the SSE stream (``snapshot`` first, then ``batch`` events);
* ``GET /api/state`` the current snapshot as JSON;
* ``POST /api/pause``, ``/api/resume``, ``/api/rate`` ``{"rate": r}``, ``/api/seek``
  ``{"time_s": t}`` (bag time, UTC POSIX s) — JSON bodies only, answered with
  ``{"ok": bool, "message": str}`` once the player's service answered.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import sys
import threading
import time
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped
from gnc_msgs.msg import (
    AacsMode,
    AttitudeEstimate,
    CorrectedAttitude,
    DeltaVEvent,
    PlaybackState,
    ReacquisitionEvent,
    ReacquisitionFit,
    SruFix,
)
from gnc_msgs.srv import Seek, SetRate
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from gnc_replay.core import frames
from gnc_replay.errors import ConfigError, SampleRejected
from gnc_replay.nodes import conversions as conv
from gnc_replay.params import declare, node_defaults

STATIC_DIR = Path(__file__).resolve().parent / "static"
NS = 1_000_000_000
MRAD = 1e3  # rad → mrad, for display only

_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
}

SRU_STATES = {0: "star-aided", 1: "gyro-only", 2: "reacquired"}
EKF_MODES = {0: "star-aided", 1: "gyro-only"}
PHASES = {
    0: "none",
    1: "deadband tightening",
    2: "roll turn",
    3: "yaw turn",
    4: "offset turn",
    5: "burn",
    6: "offset unwind",
    7: "yaw unwind",
    8: "roll unwind",
    9: "post burn",
    10: "wheel spin-down",
    11: "wheel bias",
    12: "SID suspend",
}
FIT_METHODS = {0: "scale factor + drift", 1: "linear interpolation", 2: "joint"}
DV_KINDS = {0: "main engine", 1: "RCS maneuver", 2: "wheel bias", 3: "other RCS"}
PLAYBACK_STATES = {0: "playing", 1: "paused", 2: "stopped", 3: "finished"}

#: Latched state topic of the player (transient local, like the player publishes it).
LATCHED_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: /clock: only the latest value matters.
CLOCK_QOS = QoSProfile(
    depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)


def level_of(value: float | None, limit: float, warn_fraction: float) -> str:
    """Alarm level of a non-negative value against a limit: ``ok``, ``warn`` or ``alarm``."""
    if value is None or limit <= 0.0:
        return "ok"
    if value > limit:
        return "alarm"
    if value > warn_fraction * limit:
        return "warn"
    return "ok"


class _Truth:
    """Truth attitude history (J2000→body), chunked, bounded, reset on a backward seek."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self.count = 0
        self.last_ns: int | None = None

    def extend(self, items: list[tuple[int, tuple[float, float, float, float]]]) -> None:
        if not items:
            return
        items.sort(key=lambda it: it[0])
        if self.last_ns is not None and items[0][0] < self.last_ns:
            self.chunks.clear()  # a seek back: the old history would break the search
            self.count = 0
        t = np.fromiter((it[0] for it in items), dtype=np.int64, count=len(items))
        q = np.array([it[1] for it in items], dtype=np.float64)
        self.chunks.append((t, q))
        self.count += len(items)
        self.last_ns = int(t[-1])
        while self.count > self.limit and len(self.chunks) > 1:
            self.count -= self.chunks.pop(0)[0].shape[0]

    def load(self, t: np.ndarray, q: np.ndarray) -> None:
        """Replace the history with a whole bag's truth (sorted stamps), thinned to the limit."""
        step = max(1, -(-t.shape[0] // self.limit))
        self.chunks = [(t[::step], q[::step])]
        self.count = self.chunks[0][0].shape[0]
        self.last_ns = int(t[-1]) if t.shape[0] else None

    def at(
        self, stamps_ns: np.ndarray, tolerance_ns: int, recent_chunks: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Truth at ``stamps_ns`` by slerp between bracketing samples.

        Returns:
            (ok mask (N,), q (N, 4)); rows without truth within ``tolerance_ns`` are not ok.
        """
        n = stamps_ns.shape[0]
        chunks = self.chunks if recent_chunks is None else self.chunks[-recent_chunks:]
        if not chunks or n == 0:
            return np.zeros(n, dtype=bool), np.tile(frames.identity(), (n, 1))
        tt = np.concatenate([c[0] for c in chunks])
        tq = np.concatenate([c[1] for c in chunks])
        hi = np.clip(np.searchsorted(tt, stamps_ns, side="left"), 0, tt.shape[0] - 1)
        lo = np.clip(hi - 1, 0, None)
        exact = tt[hi] == stamps_ns
        lo = np.where(exact, hi, lo)
        gap = tt[hi] - tt[lo]
        inside = (tt[lo] <= stamps_ns) & (stamps_ns <= tt[hi])
        near = np.minimum(np.abs(stamps_ns - tt[lo]), np.abs(tt[hi] - stamps_ns)) <= tolerance_ns
        ok = (exact | (inside & (gap <= 2 * tolerance_ns))) | (near & (gap == 0))
        frac = np.where(gap > 0, (stamps_ns - tt[lo]) / np.where(gap > 0, gap, 1), 0.0)
        q = frames.slerp(tq[lo], tq[hi], np.clip(frac, 0.0, 1.0))
        return ok, q


class DashboardModel:
    """Everything the page shows, fed from ROS callbacks, flushed into batches.

    ROS callbacks call the ``add_*`` methods (cheap: a lock and an append). A background
    thread calls :meth:`flush` every ``update_period_s``; it turns pending input into one
    batch (a JSON string), appends it to a short list of recent batches and the bounded
    history, and wakes the streaming clients.
    """

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = config
        self.lock = threading.Lock()
        self.changed = threading.Condition(threading.Lock())
        self.closed = False
        self.seq = 0
        self._batches: collections.deque[tuple[int, str]] = collections.deque(maxlen=64)
        points = int(config["history_points"])
        self.est: collections.deque[list[Any]] = collections.deque(maxlen=points)
        self.corr: collections.deque[list[Any]] = collections.deque(maxlen=points)
        self.timeline: collections.deque[list[Any]] = collections.deque(maxlen=points)
        self.reacq: dict[str, dict[str, Any]] = {}
        self.dv: dict[str, dict[str, Any]] = {}
        self.diag: dict[str, dict[str, Any]] = {}
        self.truth_dv: dict[str, np.ndarray] = {}  # event id → true ΔV (m/s, ICRF)
        #: set by the node while truth is on its way (topic subscribed, bag being read):
        #: estimates then wait up to ``truth_wait_s`` for truth at their stamps
        self.truth_expected = False
        self.state: dict[str, Any] = {
            "sim_time_s": None,
            "playback": None,
            "estimate": None,
            "counts": collections.Counter(),
            "last_control": None,
            "truth": False,
        }
        self.alarms: list[dict[str, Any]] = []
        self._truth = _Truth(int(config["truth_history_limit"]))
        # pending input, guarded by self.lock
        self._p_est: list[Any] = []
        self._p_truth: list[Any] = []
        self._p_corr: list[Any] = []
        self._p_misc: list[tuple[str, Any]] = []
        self._held: list[tuple[int, Any]] = []  # estimates waiting for truth: (flush no., item)
        self._held_corr: list[tuple[int, Any]] = []  # corrected chunks waiting for truth
        self._flushes = 0
        self._last_lane: dict[str, Any] = {}
        self._last_plot_ns: int | None = None
        self._counts: collections.Counter[str] = collections.Counter()
        #: Messages counted by the ROS callbacks before they thin a stream out (written
        #: by the executor thread only).
        self.received: collections.Counter[str] = collections.Counter()
        self._sim_ns: int | None = None
        self._clock_ns: int | None = None

    # -- input (ROS callback threads) ------------------------------------------------

    def add_estimate(self, item: Any) -> None:
        with self.lock:
            self._p_est.append(item)

    def add_truth(self, item: Any) -> None:
        with self.lock:
            self._p_truth.append(item)

    def add_corrected(self, item: Any) -> None:
        with self.lock:
            self._p_corr.append(item)

    def add(self, kind: str, item: Any) -> None:
        """Any low-rate input: ``sru``, ``mode``, ``reacq``, ``fit``, ``dv``, ``diag``,
        ``playback``, ``clock``, ``control``."""
        with self.lock:
            self._p_misc.append((kind, item))

    # -- output (flusher and HTTP threads) -------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The whole history so far (what a late-joining client gets)."""
        with self.lock:
            return {
                "seq": self.seq,
                "config": self._public_config(),
                "est": list(self.est),
                "corr": list(self.corr),
                "timeline": list(self.timeline),
                "reacq": list(self.reacq.values()),
                "dv": list(self.dv.values()),
                "diag": list(self.diag.values()),
                "state": self._state_json(),
                "alarms": list(self.alarms),
            }

    def batches_since(self, seq: int) -> list[str] | None:
        """JSON batches after ``seq``; None when some were already dropped (resync)."""
        with self.lock:
            out = [text for s, text in self._batches if s > seq]
            if self._batches and self._batches[0][0] > seq + 1 and self.seq > seq:
                return None
            if not self._batches and self.seq > seq:
                return None
            return out

    def wait(self, seq: int, timeout: float) -> bool:
        """Block until a batch after ``seq`` exists or the model closes; True when one does."""
        with self.changed:
            return self.changed.wait_for(lambda: self.seq > seq or self.closed, timeout) and (
                self.seq > seq
            )

    def close(self) -> None:
        with self.changed:
            self.closed = True
            self.changed.notify_all()

    def _public_config(self) -> dict[str, Any]:
        keys = (
            "knowledge_limit_rad",
            "warn_fraction",
            "time_since_fix_limit_s",
            "fit_residual_limit_rad",
            "dv_sigma_limit_m_s",
            "field_magnitude_nT",
            "update_period_s",
        )
        return {k: self.config[k] for k in keys} | {
            "phases": PHASES,
            "sru_states": SRU_STATES,
            "ekf_modes": EKF_MODES,
            "playback_states": PLAYBACK_STATES,
        }

    def _state_json(self) -> dict[str, Any]:
        s = dict(self.state)
        s["counts"] = dict(self._counts + self.received)
        return s

    # -- flush (flusher thread) --------------------------------------------------------

    def flush(self) -> bool:
        """Turn pending input into one batch; return True when a batch was made."""
        with self.lock:
            est, self._p_est = self._p_est, []
            truth, self._p_truth = self._p_truth, []
            corr, self._p_corr = self._p_corr, []
            misc, self._p_misc = self._p_misc, []
        self._flushes += 1
        if not (est or truth or corr or misc or self._held or self._held_corr):
            return False
        batch: dict[str, Any] = {
            "est": [],
            "corr": [],
            "timeline": [],
            "reacq": [],
            "dv": [],
            "diag": [],
        }
        self._counts["/truth/attitude"] += len(truth)
        self._counts["/attitude/corrected"] += len(corr)
        self._truth.extend(truth)
        for kind, item in misc:
            self._misc(kind, item, batch)
        self._estimates(est, batch)
        corr = self._held_corr + [(self._flushes, item) for item in corr]
        self._held_corr = []
        for first, item in corr:
            stamps = item[1]
            last = self._truth.last_ns
            uncovered = stamps.shape[0] > 0 and (
                (last is None and self.truth_expected) or (last is not None and stamps[-1] > last)
            )
            if uncovered and self._flushes - first < self._wait_flushes():
                self._held_corr.append((first, item))  # truth for it still on its way
            else:
                self._corrected(item, batch)
        if self._clock_ns is not None:
            self._sim_ns = self._clock_ns
        self.state["sim_time_s"] = None if self._sim_ns is None else self._sim_ns / NS
        self.state["truth"] = self._truth.last_ns is not None
        alarms = self._alarms()
        with self.lock:
            self.est.extend(batch["est"])
            self.corr.extend(batch["corr"])
            self.timeline.extend(batch["timeline"])
            self.alarms = alarms
            self.seq += 1
            batch["seq"] = self.seq
            batch["state"] = self._state_json()
            batch["alarms"] = alarms
            self._batches.append((self.seq, json.dumps(batch, separators=(",", ":"))))
        with self.changed:
            self.changed.notify_all()
        return True

    def _see(self, t_ns: int) -> None:
        if self._sim_ns is None or t_ns > self._sim_ns:
            self._sim_ns = t_ns

    def _lane(self, lane: str, t_ns: int, value: Any, batch: dict[str, Any]) -> None:
        if self._last_lane.get(lane) != value:
            self._last_lane[lane] = value
            batch["timeline"].append([t_ns / NS, lane, value])

    def _misc(self, kind: str, item: Any, batch: dict[str, Any]) -> None:
        cfg = self.config
        if kind == "sru":
            t_ns, sid_state, _valid = item
            self._see(t_ns)
            self._lane("sru", t_ns, SRU_STATES.get(sid_state, str(sid_state)), batch)
        elif kind == "mode":
            self._counts["/aacs/mode"] += 1
            self._see(item["t_ns"])
            label = PHASES.get(item["phase"], str(item["phase"]))
            if item["event_id"]:
                label = f"{label} ({item['event_id']})"
            self._lane("aacs", item["t_ns"], label, batch)
        elif kind in ("reacq", "fit"):
            self._counts[
                "/attitude/reacquisition" if kind == "reacq" else "/attitude/reacquisition/fit"
            ] += 1
            row = self.reacq.setdefault(item["suspend_id"], {"suspend_id": item["suspend_id"]})
            row.update(item)
            if kind == "reacq":
                theta = float(np.linalg.norm(item["error_body_rad"]))
                row["error_norm_rad"] = theta
                # magnetometer-equivalent: a field of magnitude B turned by θ moves by B·θ
                row["magnetometer_nT"] = theta * float(cfg["field_magnitude_nT"])
                row["level"] = level_of(
                    theta, float(cfg["knowledge_limit_rad"]), float(cfg["warn_fraction"])
                )
            if kind == "fit":
                row["method_name"] = FIT_METHODS.get(item["method"], str(item["method"]))
                row["fit_level"] = level_of(
                    item["fit_residual_rad"],
                    float(cfg["fit_residual_limit_rad"]),
                    float(cfg["warn_fraction"]),
                )
            batch["reacq"].append(row)
        elif kind == "dv":
            self._counts["/dv/event"] += 1
            item["kind_name"] = DV_KINDS.get(item["kind"], str(item["kind"]))
            item["level"] = (
                "alarm"
                if item["flagged"]
                else level_of(
                    item["sigma_magnitude_m_s"],
                    float(cfg["dv_sigma_limit_m_s"]),
                    float(cfg["warn_fraction"]),
                )
            )
            self._dv_truth(item)
            self.dv[item["event_id"] or f"#{len(self.dv)}"] = item
            batch["dv"].append(item)
        elif kind == "diag":
            self._counts["/diagnostics"] += 1
            for status in item:
                self.diag[status["name"]] = status
                batch["diag"].append(status)
        elif kind == "playback":
            self._counts["playback_state"] += 1
            item["state_name"] = PLAYBACK_STATES.get(item["state"], str(item["state"]))
            self.state["playback"] = item
            if self._clock_ns is None and item["position_s"] > 0:
                self._see(int(item["position_s"] * NS))
        elif kind == "clock":
            self._counts["/clock"] += 1
            self._clock_ns = item
        elif kind == "control":
            self.state["last_control"] = item
        elif kind == "truth_bag":
            t, q, dv_truth = item
            if t.shape[0] >= 2:
                self._truth.load(t, q)
            self.truth_dv.update(dv_truth)
            for ev in self.dv.values():
                if self._dv_truth(ev):
                    batch["dv"].append(ev)

    def _wait_flushes(self) -> int:
        """Flushes an item may wait for truth at its stamp."""
        cfg = self.config
        return max(1, round(float(cfg["truth_wait_s"]) / float(cfg["update_period_s"])))

    def _dv_truth(self, ev: dict[str, Any]) -> bool:
        """Add the true ΔV and |ΔV − truth| (m/s, ICRF) to an event row when truth has it."""
        truth = self.truth_dv.get(ev["event_id"])
        if truth is None:
            return False
        ev["truth_dv_icrf_m_s"] = [float(v) for v in truth]
        ev["error_vs_truth_m_s"] = float(np.linalg.norm(np.asarray(ev["dv_icrf_m_s"]) - truth))
        return True

    def _estimates(self, est: list[Any], batch: dict[str, Any]) -> None:
        """Match estimates against truth, decimate them for the plot, update the state."""
        cfg = self.config
        waiting = [it for _, it in self._held]
        held_since = [n for n, _ in self._held]
        items = waiting + est
        firsts = held_since + [self._flushes] * len(est)
        self._held = []
        if not items:
            return
        if self._truth.last_ns is not None or self.truth_expected:
            wait_flushes = self._wait_flushes()
            ready = []
            for it, first in zip(items, firsts, strict=True):
                covered = self._truth.last_ns is not None and it[0] <= self._truth.last_ns
                if covered or self._flushes - first >= wait_flushes:
                    ready.append(it)
                else:
                    self._held.append((first, it))
            items = ready
            if not items:
                return
        items.sort(key=lambda it: it[0])
        stamps = np.fromiter((it[0] for it in items), dtype=np.int64, count=len(items))
        q_est = np.array([it[1] for it in items], dtype=np.float64)
        sigma = np.array([it[2] for it in items], dtype=np.float64)
        tol = int(float(cfg["truth_tolerance_s"]) * NS)
        ok, q_truth = self._truth.at(stamps, tol, recent_chunks=8)
        err = np.full((len(items), 3), np.nan)
        if ok.any():
            err[ok] = frames.attitude_error(q_truth[ok], q_est[ok])
        period_ns = int(float(cfg["plot_period_s"]) * NS)
        last = self._last_plot_ns
        for k, it in enumerate(items):
            t_ns, _q, _s, mode, tsf = it
            self._see(t_ns)
            self._lane("ekf", t_ns, EKF_MODES.get(mode, str(mode)), batch)
            if last is not None and t_ns < last:
                last = None  # seek back
            if last is None or t_ns - last >= period_ns:
                last = t_ns
                batch["est"].append(self._point(t_ns, err[k], sigma[k], mode, tsf))
        self._last_plot_ns = last
        k = len(items) - 1
        t_ns, _q, _s, mode, tsf = items[k]
        e = err[k]
        self.state["estimate"] = {
            "t_s": t_ns / NS,
            "mode": EKF_MODES.get(mode, str(mode)),
            "time_since_fix_s": tsf,
            "sigma_mrad": [float(v) * MRAD for v in sigma[k]],
            "sigma_max_mrad": float(np.max(sigma[k])) * MRAD,
            "error_mrad": None if np.isnan(e[0]) else [float(v) * MRAD for v in e],
            "error_norm_mrad": None if np.isnan(e[0]) else float(np.linalg.norm(e)) * MRAD,
        }

    @staticmethod
    def _point(t_ns: int, err: np.ndarray, sigma: np.ndarray, mode: int, tsf: float) -> list[Any]:
        """One plotted estimate: [t_s, |err| mrad|None, max 1σ mrad, mode, time since fix s]."""
        e = None if np.isnan(err[0]) else round(float(np.linalg.norm(err)) * MRAD, 6)
        return [t_ns / NS, e, round(float(np.max(sigma)) * MRAD, 6), int(mode), round(tsf, 3)]

    def _corrected(self, item: Any, batch: dict[str, Any]) -> None:
        suspend_id, stamps, q, sigma = item
        n = stamps.shape[0]
        if n == 0:
            return
        step = max(1, -(-n // int(self.config["corrected_points_per_chunk"])))
        idx = np.unique(np.concatenate((np.arange(0, n, step), [n - 1])))
        stamps, q, sigma = stamps[idx], q[idx], sigma[idx]
        tol = int(float(self.config["truth_tolerance_s"]) * NS)
        ok, q_truth = self._truth.at(stamps, tol)
        err = np.full((idx.shape[0], 3), np.nan)
        if ok.any():
            err[ok] = frames.attitude_error(q_truth[ok], q[ok])
        norms = np.linalg.norm(err, axis=1)
        smax = np.max(sigma, axis=1)
        for k in range(idx.shape[0]):
            e = None if np.isnan(norms[k]) else round(float(norms[k]) * MRAD, 6)
            batch["corr"].append(
                [int(stamps[k]) / NS, e, round(float(smax[k]) * MRAD, 6), suspend_id]
            )
        row = self.reacq.get(suspend_id)
        if row is not None and ok.any():
            row["corrected_max_rad"] = max(
                row.get("corrected_max_rad", 0.0), float(np.nanmax(norms[ok]))
            )
            batch["reacq"].append(row)

    def _alarms(self) -> list[dict[str, Any]]:
        cfg = self.config
        limit = float(cfg["knowledge_limit_rad"])
        wf = float(cfg["warn_fraction"])
        out: list[dict[str, Any]] = []
        est = self.state["estimate"]
        if est is not None:
            sig = est["sigma_max_mrad"] / MRAD
            out.append(
                {
                    "id": "sigma",
                    "text": f"attitude 1σ {sig * MRAD:.3f} mrad (limit {limit * MRAD:.3f})",
                    "level": level_of(sig, limit, wf),
                }
            )
            if est["error_norm_mrad"] is not None:
                e = est["error_norm_mrad"] / MRAD
                out.append(
                    {
                        "id": "error",
                        "text": f"attitude error {e * MRAD:.3f} mrad (limit {limit * MRAD:.3f})",
                        "level": level_of(e, limit, wf),
                    }
                )
            tsf = float(est["time_since_fix_s"])
            out.append(
                {
                    "id": "time_since_fix",
                    "text": f"time since fix {tsf:.0f} s",
                    "level": level_of(tsf, float(cfg["time_since_fix_limit_s"]), wf),
                }
            )
        worst = max((s["level"] for s in self.diag.values()), default=0)
        if self.diag:
            out.append(
                {
                    "id": "diagnostics",
                    "text": f"diagnostics: worst level {worst}",
                    "level": "ok" if worst == 0 else "warn" if worst == 1 else "alarm",
                }
            )
        for row in self.reacq.values():
            if row.get("level", "ok") != "ok":
                out.append(
                    {
                        "id": f"reacq:{row['suspend_id']}",
                        "text": f"{row['suspend_id']}: reacquisition error "
                        f"{row['error_norm_rad'] * MRAD:.3f} mrad",
                        "level": row["level"],
                    }
                )
        for ev in self.dv.values():
            if ev["level"] != "ok":
                out.append(
                    {
                        "id": f"dv:{ev['event_id']}",
                        "text": f"ΔV {ev['event_id']}: "
                        + (ev["flag_reason"] or "flagged" if ev["flagged"] else "σ above limit"),
                        "level": ev["level"],
                    }
                )
        return out


class _Handler(BaseHTTPRequestHandler):
    """HTTP handler; ``server.dashboard`` is the owning :class:`DashboardNode`."""

    server: _Server
    protocol_version = "HTTP/1.1"
    error_content_type = "text/plain; charset=utf-8"
    error_message_format = "%(code)d %(message)s\n"

    def log_message(self, format: str, *args: Any) -> None:
        """Silence the per-request log on stderr."""

    def _host_ok(self) -> bool:
        host = (self.headers.get("Host") or "").lower()
        if host in self.server.allowed_hosts:
            return True
        self.send_error(HTTPStatus.FORBIDDEN, "unexpected Host header")
        return False

    def _send(self, code: int, body: bytes, content_type: str) -> None:
        self.send_response(code)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, code: int, obj: Any) -> None:
        self._send(code, json.dumps(obj).encode(), "application/json")

    def do_GET(self) -> None:
        if not self._host_ok():
            return
        path = self.path.split("?", 1)[0]
        dash = self.server.dashboard
        if path in ("/", "/index.html"):
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/") :])
        elif path == "/events":
            self._events()
        elif path == "/api/state":
            self._json(HTTPStatus.OK, dash.model.snapshot())
        else:
            self.send_error(HTTPStatus.NOT_FOUND)

    def do_POST(self) -> None:
        if not self._host_ok():
            return
        if not (self.headers.get("Content-Type") or "").startswith("application/json"):
            self.send_error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "JSON body required")
            return
        length = int(self.headers.get("Content-Length") or 0)
        try:
            body = json.loads(self.rfile.read(length) or b"{}")
        except ValueError:
            self.send_error(HTTPStatus.BAD_REQUEST, "invalid JSON")
            return
        action = self.path.split("?", 1)[0].removeprefix("/api/")
        try:
            ok, message = self.server.dashboard.control(action, body)
        except (KeyError, TypeError, ValueError) as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"ok": False, "message": str(exc)})
            return
        self._json(HTTPStatus.OK, {"ok": ok, "message": message})

    def _static(self, name: str) -> None:
        files = self.server.static_files
        if name not in files:
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        path = files[name]
        self._send(
            HTTPStatus.OK,
            path.read_bytes(),
            _CONTENT_TYPES.get(path.suffix, "application/octet-stream"),
        )

    def _events(self) -> None:
        model = self.server.dashboard.model
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        try:
            snap = model.snapshot()
            seq = snap["seq"]
            self._event("snapshot", json.dumps(snap, separators=(",", ":")))
            while not model.closed:
                if not model.wait(seq, timeout=10.0):
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    continue
                batches = model.batches_since(seq)
                if batches is None:  # fell behind: start over from a snapshot
                    snap = model.snapshot()
                    seq = snap["seq"]
                    self._event("snapshot", json.dumps(snap, separators=(",", ":")))
                    continue
                for text in batches:
                    self._event("batch", text, flush=False)
                self.wfile.flush()
                seq += len(batches)
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            pass

    def _event(self, name: str, data: str, flush: bool = True) -> None:
        self.wfile.write(f"event: {name}\ndata: {data}\n\n".encode())
        if flush:
            self.wfile.flush()


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A browser closing its connection early is not an error worth a traceback."""
        import sys

        if not isinstance(sys.exc_info()[1], ConnectionError | TimeoutError):
            super().handle_error(request, client_address)

    dashboard: DashboardNode
    static_files: dict[str, Path]
    allowed_hosts: set[str]


class DashboardNode(Node):
    """The ops dashboard node: subscriptions, bounded history, HTTP server on loopback.

    Parameters (defaults in ``config/dashboard.yaml``): ``host``, ``port`` (0 = a free
    port, logged), ``player_node``, ``playback_state_topic``, ``update_period_s``,
    ``plot_period_s``, ``history_points``, ``truth_history_limit``,
    ``corrected_points_per_chunk``, ``truth_source``, ``truth_period_s``,
    ``truth_tolerance_s``, ``truth_wait_s``,
    ``knowledge_limit_rad``, ``warn_fraction``, ``time_since_fix_limit_s``,
    ``fit_residual_limit_rad``, ``dv_sigma_limit_m_s``, ``field_magnitude_nT``,
    ``service_timeout_s``, ``queue_depth``.
    """

    PARAMS: ClassVar[tuple[tuple[str, str, float | None, float | None], ...]] = (
        ("host", "interface to serve on; 127.0.0.1 keeps it on this machine", None, None),
        ("port", "TCP port of the page; 0 = pick a free one (logged)", 0, 65535),
        ("player_node", "fully qualified name of the player node (its services)", None, None),
        ("playback_state_topic", "the player's latched gnc_msgs/PlaybackState topic", None, None),
        ("update_period_s", "s (wall clock) between batched page updates", 0.02, 10.0),
        ("plot_period_s", "s (sim time) between plotted estimate points", 0.0, 3600.0),
        ("max_points_per_s", "estimates taken per s of wall clock at most; 0 = all", 0.0, 1e6),
        ("history_points", "points kept per plotted series and timeline", 10, 10_000_000),
        ("truth_history_limit", "truth samples kept to compare corrected history", 10, 1e8),
        ("corrected_points_per_chunk", "plotted points per corrected chunk", 2, 1_000_000),
        ("truth_source", "auto | bag | topic | none: where truth comes from", None, None),
        ("truth_period_s", "s (sim time) between truth samples kept; 0 = all", 0.0, 3600.0),
        ("truth_tolerance_s", "s, largest gap to interpolate truth over", 0.0, 3600.0),
        ("truth_wait_s", "s (wall) an estimate waits for truth at its stamp", 0.0, 60.0),
        ("knowledge_limit_rad", "rad, attitude knowledge limit (limit line, alarm)", 0.0, 1.0),
        ("warn_fraction", "fraction of a limit above which a value turns amber", 0.0, 1.0),
        ("time_since_fix_limit_s", "s without an SRU fix before the alarm", 0.0, 1e7),
        ("fit_residual_limit_rad", "rad, reacquisition fit residual limit", 0.0, 1.0),
        ("dv_sigma_limit_m_s", "m/s, 1-sigma of |dV| above which an event is marked", 0.0, 1e3),
        ("field_magnitude_nT", "nT, field magnitude for the magnetometer equivalent", 0.0, 1e9),
        ("service_timeout_s", "s to wait for a player service", 0.1, 120.0),
        ("queue_depth", "subscription queue depth (KEEP_LAST, reliable)", 1, 100_000),
    )

    def __init__(self, node_name: str = "dashboard", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = node_defaults("dashboard")
        cfg: dict[str, Any] = {}
        for name, description, low, high in self.PARAMS:
            cfg[name] = declare(self, name, defaults[name], description, low=low, high=high)
        self.config = cfg
        self.model = DashboardModel(cfg)
        qos = QoSProfile(
            depth=int(cfg["queue_depth"]),
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        # High-rate streams: best effort, so a slow dashboard never holds a publisher back.
        stream = QoSProfile(
            depth=int(cfg["queue_depth"]),
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.BEST_EFFORT,
        )
        m = self.model
        self._subscribe_estimate(stream)
        self._stream_qos = stream
        self._truth_subscribed = False
        self._truth_bags: str | None = None
        source = str(cfg["truth_source"])
        if source not in ("auto", "bag", "topic", "none"):
            raise ConfigError(f"truth_source must be auto, bag, topic or none, not {source!r}")
        self._want_truth_topic = source == "topic"
        self._started = time.monotonic()
        self._truth_timer = self.create_timer(
            0.5, self._check_truth_source, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        self._subscribe(
            CorrectedAttitude, "/attitude/corrected", qos, conv.dashboard_corrected, m.add_corrected
        )
        self._subscribe_sru_states(stream)
        self._subscribe(
            AacsMode, "/aacs/mode", qos, conv.dashboard_mode, lambda v: m.add("mode", v)
        )
        self._subscribe(
            ReacquisitionEvent, "/attitude/reacquisition", qos,
            conv.dashboard_reacquisition, lambda v: m.add("reacq", v),
        )  # fmt: skip
        self._subscribe(
            ReacquisitionFit, "/attitude/reacquisition/fit", qos,
            conv.dashboard_fit, lambda v: m.add("fit", v),
        )  # fmt: skip
        self._subscribe(
            DeltaVEvent, "/dv/event", qos, conv.dashboard_delta_v, lambda v: m.add("dv", v)
        )
        self._subscribe(
            DiagnosticArray, "/diagnostics", qos, conv.dashboard_diagnostics,
            lambda v: m.add("diag", v),
        )  # fmt: skip
        self._subscribe(
            PlaybackState, str(cfg["playback_state_topic"]), LATCHED_QOS,
            conv.dashboard_playback, self._on_playback,
        )  # fmt: skip
        self._subscribe(
            Clock, "/clock", CLOCK_QOS, conv.dashboard_clock,
            lambda v: m.add("clock", v),
        )  # fmt: skip
        player = str(cfg["player_node"]).rstrip("/")
        self._player_clients = {
            "pause": self.create_client(Trigger, f"{player}/pause"),
            "resume": self.create_client(Trigger, f"{player}/resume"),
            "rate": self.create_client(SetRate, f"{player}/set_rate"),
            "seek": self.create_client(Seek, f"{player}/seek"),
        }
        self._server = self._start_server(str(cfg["host"]), int(cfg["port"]))
        self.port = int(self._server.server_address[1])
        self.url = f"http://{self._url_host(str(cfg['host']))}:{self.port}/"
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._server.serve_forever, name="dashboard-http", daemon=True),
            threading.Thread(target=self._flush_loop, name="dashboard-flush", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        self.get_logger().info(f"dashboard on {self.url}")

    @staticmethod
    def _url_host(host: str) -> str:
        return f"[{host}]" if ":" in host else host

    def _subscribe(
        self,
        msg_type: Any,
        topic: str,
        qos: QoSProfile,
        convert: Callable[[Any], Any],
        sink: Callable[[Any], None],
    ) -> None:
        logger = self.get_logger()

        def callback(msg: Any) -> None:
            try:
                sink(convert(msg))
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)

        self.create_subscription(msg_type, topic, callback, qos)

    def _subscribe_estimate(self, qos: QoSProfile) -> None:
        """Raw /attitude/estimate, thinned in the callback before it is decoded.

        An estimate is taken when its mode differs from the last one taken, or when
        ``plot_period_s`` of sim time and ``1 / max_points_per_s`` of wall time have
        passed since then (a replay at ``--max`` runs ~900× real time: the page cannot
        show more). The newest estimate not taken waits in ``_newest`` and is taken by
        the flush thread, so the current values on the page are never stale.
        """
        period_ns = int(float(self.config["plot_period_s"]) * NS)
        rate = float(self.config["max_points_per_s"])
        min_wall = 1.0 / rate if rate > 0.0 else 0.0
        taken: dict[str, Any] = {"t": None, "wall": -math.inf, "mode": None}
        self._newest: bytes | None = None
        logger = self.get_logger()
        received = self.model.received

        def callback(data: bytes) -> None:
            received["/attitude/estimate"] += 1
            try:
                t, mode = conv.dashboard_estimate_mode_raw(data)
                last = taken["t"]
                now = time.monotonic()
                due = last is None or t < last or mode != taken["mode"]
                if not due and (t - last < period_ns or now - taken["wall"] < min_wall):
                    self._newest = data
                    return
                item = conv.dashboard_estimate_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            taken.update(t=t, wall=now, mode=mode)
            self._newest = None
            self.model.add_estimate(item)

        self.create_subscription(AttitudeEstimate, "/attitude/estimate", callback, qos, raw=True)

    def _take_newest(self) -> None:
        """Flush thread: hand the newest estimate not taken by the callback to the model."""
        data, self._newest = self._newest, None
        if data is not None:
            with contextlib.suppress(SampleRejected):
                self.model.add_estimate(conv.dashboard_estimate_raw(data))

    def _subscribe_sru_states(self, qos: QoSProfile) -> None:
        """Raw /sru/attitude: only the star-ID state is read, and only changes are kept."""
        last: list[tuple[int, bool]] = []
        logger = self.get_logger()
        received = self.model.received
        add = self.model.add

        def callback(data: bytes) -> None:
            received["/sru/attitude"] += 1
            try:
                t, state, valid = conv.dashboard_sru_state_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            if last and last[0] == (state, valid):
                return
            last[:] = [(state, valid)]
            add("sru", (t, state, valid))

        self.create_subscription(SruFix, "/sru/attitude", callback, qos, raw=True)

    def _check_truth_source(self) -> None:
        """Subscribe to /truth/attitude when asked to, or in ``auto`` when no player
        named a readable bag within ``truth_wait_s`` + 2 s (runs on the executor)."""
        source = str(self.config["truth_source"])
        waited = time.monotonic() - self._started > float(self.config["truth_wait_s"]) + 2.0
        if self._want_truth_topic or (source == "auto" and self._truth_bags is None and waited):
            self._subscribe_truth()
        if self._truth_subscribed or source in ("bag", "none"):
            self._truth_timer.cancel()

    def _on_playback(self, item: dict[str, Any]) -> None:
        self.model.add("playback", item)
        source = str(self.config["truth_source"])
        if source in ("auto", "bag") and item["bag"] and item["bag"] != self._truth_bags:
            self._truth_bags = item["bag"]
            self.model.truth_expected = True
            threading.Thread(
                target=self._load_truth, args=(item["bag"],), name="dashboard-truth", daemon=True
            ).start()

    def _load_truth(self, bags: str) -> None:
        """Read the truth of the bag(s) being played (a thread); fall back to the topic."""
        from gnc_replay.io.truth import read_truth

        stamps, quats, dv = [], [], {}
        for path in bags.split(","):
            try:
                truth = read_truth(Path(path))
            except Exception as exc:  # BagError, or whatever a bag without truth raises
                with contextlib.suppress(Exception):  # the node may be shutting down
                    self.get_logger().info(f"dashboard: no truth from {path} ({exc})")
                continue
            stamps.append(truth.stamp_ns)
            quats.append(truth.attitude)
            dv.update(truth.dv_icrf)
        t = np.concatenate(stamps) if stamps else np.zeros(0, dtype=np.int64)
        q = np.concatenate(quats) if quats else np.zeros((0, 4))
        order = np.argsort(t, kind="stable")
        self.model.add("truth_bag", (t[order], q[order], dv))
        if t.shape[0] >= 2:
            with contextlib.suppress(Exception):
                self.get_logger().info(f"dashboard: {t.shape[0]} truth attitudes from the bag")
        elif str(self.config["truth_source"]) == "auto":
            self._want_truth_topic = True  # the executor thread subscribes (timer)
        else:
            self.model.truth_expected = False

    def _subscribe_truth(self) -> None:
        """Raw /truth/attitude, thinned to one sample per ``truth_period_s`` of sim time.

        Truth comes at every IRU sample (8 Hz); the stamp is read from the first bytes
        of the CDR buffer and the rest is decoded only for the samples kept.
        """
        if self._truth_subscribed:
            return
        self._truth_subscribed = True
        self.model.truth_expected = True
        qos = self._stream_qos
        period_ns = int(float(self.config["truth_period_s"]) * NS)
        last: list[int] = []
        logger = self.get_logger()
        add = self.model.add_truth

        def callback(data: bytes) -> None:
            t = conv.stamp_raw(data)
            if t is not None and last and 0 <= t - last[0] < period_ns:
                return
            try:
                item = conv.dashboard_truth_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            last[:] = [item[0]]
            add(item)

        self.create_subscription(QuaternionStamped, "/truth/attitude", callback, qos, raw=True)

    def _start_server(self, host: str, port: int) -> _Server:
        import socket

        _Server.address_family = socket.AF_INET6 if ":" in host else socket.AF_INET
        server = _Server((host, port), _Handler)
        server.dashboard = self
        server.static_files = {p.name: p for p in STATIC_DIR.iterdir() if p.is_file()}
        bound = int(server.server_address[1])
        names = {"127.0.0.1", "localhost", "[::1]", self._url_host(host).lower()}
        server.allowed_hosts = {f"{n}:{bound}" for n in names} | (
            {"127.0.0.1", "localhost"} if bound == 80 else set()
        )
        return server

    def _flush_loop(self) -> None:
        period = float(self.config["update_period_s"])
        while not self._stop.wait(period):
            try:
                self._take_newest()
                self.model.flush()
            except Exception as exc:  # keep the page alive whatever one batch did
                self.get_logger().error(f"dashboard flush failed: {exc!r}")

    # -- replay controls ---------------------------------------------------------------

    def control(self, action: str, body: dict[str, Any]) -> tuple[bool, str]:
        """Call the player's service for ``action`` and wait for its answer.

        Must not run on the executor thread that spins this node (it blocks until the
        response arrives, which that executor delivers).

        Args:
            action: ``pause``, ``resume``, ``rate`` (body ``rate`` > 0) or ``seek`` (body
                ``time_s``: bag time, UTC POSIX s).

        Returns:
            (success, message).

        Raises:
            KeyError, ValueError: on an unknown action or a bad argument.
        """
        client = self._player_clients[action]
        if action in ("pause", "resume"):
            request: Any = Trigger.Request()
        elif action == "rate":
            rate = float(body["rate"])
            if not rate > 0.0:
                raise ValueError(f"rate must be > 0, got {rate}")
            request = SetRate.Request(rate=rate)
        else:
            t = float(body["time_s"])
            request = Seek.Request(time=conv.ns_to_time(round(t * NS)))
        if not client.service_is_ready():
            result = (False, f"service {client.srv_name} is not available")
            self.model.add("control", {"action": action, "ok": False, "message": result[1]})
            return result
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(float(self.config["service_timeout_s"])):
            future.cancel()
            ok, message = False, f"service {client.srv_name} did not answer"
        else:
            response = future.result()
            ok = bool(response.success)
            message = str(getattr(response, "message", ""))
        self.model.add("control", {"action": action, "ok": ok, "message": message})
        return ok, message

    def destroy_node(self) -> None:
        """Stop the HTTP server and the flusher, then destroy the node."""
        self._stop.set()
        self.model.close()
        self._server.shutdown()
        self._server.server_close()
        for thread in self._threads:
            thread.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the node alone (the same as ``gnc-replay node dashboard``) until Ctrl-C."""
    from gnc_replay.nodes import common

    return common.main_for("dashboard", args)


if __name__ == "__main__":
    sys.exit(main())
