"""What the dashboard page shows: a bounded history fed by ROS callbacks, sent in batches.

:class:`DashboardModel` takes the converted topic values (:mod:`.conversions`), matches
estimates against truth (:class:`~gnc_replay.nodes.dashboard.truth.TruthHistory`),
decimates them for the plots and turns each flush into one JSON batch for the page.
Labels and alarm levels are presentation only: no estimation here.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from typing import Any

import numpy as np

from gnc_replay.core import frames
from gnc_replay.nodes.dashboard import alarms as al
from gnc_replay.nodes.dashboard.bagfeed import RawRelease, StateRelease
from gnc_replay.nodes.dashboard.dvlive import LiveDv
from gnc_replay.nodes.dashboard.telemetry import STALE_AFTER_S
from gnc_replay.nodes.dashboard.truth import TruthHistory

NS = 1_000_000_000
MRAD = 1e3  # rad → mrad, for display only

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
#: Raw samples kept per raw page; the onboard attitude is compared within this gap (s).
RAW_POINTS = 5000
ONBOARD_TOLERANCE_S = 5.0
#: Wall s an estimate waits for truth while the node still reads it from the played bag.
TRUTH_LOADING_WAIT_S = 20.0


def level_of(value: float | None, limit: float, warn_fraction: float) -> str:
    """Alarm level of a non-negative value against a limit: ``ok``, ``warn`` or ``alarm``."""
    if value is None or limit <= 0.0:
        return "ok"
    if value > limit:
        return "alarm"
    if value > warn_fraction * limit:
        return "warn"
    return "ok"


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
        #: set by the node while it reads the played bag's truth: estimates then wait for
        #: it up to :data:`TRUTH_LOADING_WAIT_S` (reading a 5-h bag takes a few seconds)
        self.truth_loading = False
        self.state: dict[str, Any] = {
            "sim_time_s": None,
            "playback": None,
            "estimate": None,
            "counts": collections.Counter(),
            "last_control": None,
            "truth": False,
        }
        self.alarms: list[dict[str, Any]] = []
        self.limits = al.limits_from_config(config)
        self.alarm_book = al.AlarmBook(int(config["alarm_history_limit"]))
        self.suspends = al.PlannedSuspends()
        self.live_dv = LiveDv()
        self._truth = TruthHistory(int(config["truth_history_limit"]))
        #: onboard attitude (/aacs/attitude), for onboard − EKF and corrected − onboard
        self._onboard = TruthHistory(int(config["truth_history_limit"]))
        #: raw page → its latest samples ``[t_s, {name: value}]`` (:mod:`.telemetry`)
        self.raw: dict[str, collections.deque[list[Any]]] = {}
        #: the played bag's raw samples, handed out as the sim time reaches them (.bagfeed)
        self._raw_feed: RawRelease | None = None
        #: the played bag's SRU and AACS mode states, likewise (.bagfeed)
        self._state_feed: StateRelease | None = None
        # pending input, guarded by self.lock
        self._p_est: list[Any] = []
        self._p_truth: list[Any] = []
        self._p_corr: list[Any] = []
        self._p_misc: list[tuple[str, Any]] = []
        self._held: list[tuple[int, Any]] = []  # estimates waiting for truth: (flush no., item)
        self._held_corr: list[tuple[int, Any]] = []  # corrected chunks waiting for truth
        self._flushes = 0
        self._acks: list[dict[str, Any]] = []  # history entries of acknowledgements not yet sent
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
                "raw": {page: list(d) for page, d in self.raw.items()},
                "alarm_history": list(self.alarm_book.history),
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
        keys = ("knowledge_limit_rad", "warn_fraction", "field_magnitude_nT", "update_period_s")
        return {k: self.config[k] for k in keys} | {
            "alarm_limits": {k: lim.describe() for k, lim in self.limits.items()},
            "phases": PHASES,
            "sru_states": SRU_STATES,
            "ekf_modes": EKF_MODES,
            "playback_states": PLAYBACK_STATES,
            "stale_after_s": STALE_AFTER_S,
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
        if self._state_feed is not None:
            misc = self._state_feed.until(self._horizon(est, misc)) + misc
        if not (est or truth or corr or misc or self._held or self._held_corr):
            return False
        batch: dict[str, Any] = {
            "est": [],
            "corr": [],
            "timeline": [],
            "reacq": [],
            "dv": [],
            "diag": [],
            "raw": {},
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
        if self._raw_feed is not None and self._sim_ns is not None:
            for page, rows in self._raw_feed.until(self._sim_ns / NS).items():
                for sample in rows:
                    self._misc("raw", (page, sample), batch)
        self.state["truth"] = self._truth.last_ns is not None
        self.state["dv_live"] = self.live_dv.rows(self.truth_dv)
        with self.lock:
            self.est.extend(batch["est"])
            self.corr.extend(batch["corr"])
            self.timeline.extend(batch["timeline"])
            alarms, batch["alarm_history"] = self._alarms()
            self.alarms = alarms
            self.seq += 1
            batch["seq"] = self.seq
            batch["state"] = self._state_json()
            batch["alarms"] = alarms
            self._batches.append((self.seq, json.dumps(batch, separators=(",", ":"))))
        with self.changed:
            self.changed.notify_all()
        return True

    def _horizon(self, est: list[Any], misc: list[tuple[str, Any]]) -> int:
        """Sim time (ns) the replay has reached, with this flush's input: the states of the
        bag up to it go in before the estimates (their suspend spans, phases)."""
        base = self._sim_ns if self._clock_ns is None else self._clock_ns
        times = [it[0] for it in est] + [it for kind, it in misc if kind == "clock"]
        return int(max([*times, base if base is not None else -1]))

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
            self.suspends.mode(item["t_ns"], item["phase"], item["event_id"])
            self.live_dv.mode(item["t_ns"], item["phase"], item["event_id"], item["commanded_m_s"])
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
                row["level"] = self.limits["reacq"].severity(theta).level
            if kind == "fit":
                row["method_name"] = FIT_METHODS.get(item["method"], str(item["method"]))
                row["fit_level"] = self.limits["fit"].severity(item["fit_residual_rad"]).level
            batch["reacq"].append(row)
        elif kind == "dv":
            self._counts["/dv/event"] += 1
            item["kind_name"] = DV_KINDS.get(item["kind"], str(item["kind"]))
            item["level"] = (
                "alarm"
                if item["flagged"]
                else self.limits["dv_sigma"].severity(item["sigma_magnitude_m_s"]).level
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
        elif kind == "raw":
            page, sample = item
            self.raw.setdefault(page, collections.deque(maxlen=RAW_POINTS)).append(sample)
            batch["raw"].setdefault(page, []).append(sample)
        elif kind == "onboard":
            self._onboard.extend(item)
        elif kind == "raw_feed":
            self._raw_feed = RawRelease(item)
        elif kind == "state_feed":
            self._state_feed = StateRelease(item)
        elif kind == "lane":  # a timeline state known otherwise (a review: the products)
            self._lane(item[0], item[1], item[2], batch)
        elif kind == "inc":
            self._counts["/dv/increment"] += 1
            self.live_dv.add(*item)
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
        wait = float(cfg["truth_wait_s"])
        if self.truth_loading:
            wait = max(wait, TRUTH_LOADING_WAIT_S)
        return max(1, round(wait / float(cfg["update_period_s"])))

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
        truth_due = self._truth.last_ns is not None or self.truth_expected
        onboard_last = self._onboard.last_ns  # once seen, estimates wait for it as for truth
        if truth_due or onboard_last is not None:
            wait_flushes = self._wait_flushes()
            ready = []
            for it, first in zip(items, firsts, strict=True):
                covered = (
                    not truth_due
                    or (self._truth.last_ns is not None and it[0] <= self._truth.last_ns)
                ) and (onboard_last is None or it[0] <= onboard_last)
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
        onb = self._versus_onboard(stamps, q_est, onboard_first=True)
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
                batch["est"].append(
                    self._point(t_ns, err[k], sigma[k], mode, tsf) + _axes(err[k], sigma[k], onb[k])
                )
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
        fix = self._versus_onboard(stamps, q, onboard_first=False)
        for k in range(idx.shape[0]):
            e = None if np.isnan(norms[k]) else round(float(norms[k]) * MRAD, 6)
            batch["corr"].append(
                [
                    int(stamps[k]) / NS,
                    e,
                    round(float(smax[k]) * MRAD, 6),
                    suspend_id,
                    *_axes(err[k], sigma[k], fix[k]),
                ]
            )
        row = self.reacq.get(suspend_id)
        if row is not None and ok.any():
            row["corrected_max_rad"] = max(
                row.get("corrected_max_rad", 0.0), float(np.nanmax(norms[ok]))
            )
            batch["reacq"].append(row)

    def _versus_onboard(self, stamps: np.ndarray, q: np.ndarray, onboard_first: bool) -> np.ndarray:
        """Per-axis rotation (rad, body) between the onboard attitude and ``q`` at ``stamps``:
        onboard relative to ``q`` (``onboard_first``: onboard − EKF) or ``q`` relative to
        onboard (corrected − onboard, the back-correction); NaN where onboard is unknown."""
        out = np.full((stamps.shape[0], 3), np.nan)
        if self._onboard.last_ns is None or stamps.shape[0] == 0:
            return out
        recent = 8 if onboard_first else None  # live estimates: only the newest onboard
        ok, q_onb = self._onboard.at(stamps, int(ONBOARD_TOLERANCE_S * NS), recent_chunks=recent)
        if ok.any():
            a, b = (q_onb[ok], q[ok]) if onboard_first else (q[ok], q_onb[ok])
            out[ok] = frames.attitude_error(a, b)
        return out

    def _alarms(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """Observe every monitored value (once per flush); the alarm rows and the history
        entries this flush made (under ``self.lock``)."""
        observations = al.observe(
            self.limits,
            self.state["estimate"],
            self.diag.values(),
            self.reacq.values(),
            self.dv.values(),
            self.suspends,
            self.config,
            self._sim_ns,
        )
        history = self.alarm_book.update(observations, self.state["sim_time_s"], time.time())
        history += self._acks
        self._acks = []
        return self.alarm_book.rows(), history

    def acknowledge(self, alarm_id: str) -> tuple[bool, str]:
        """Acknowledge alarm ``alarm_id`` (``*``: all) from the page (an HTTP thread)."""
        with self.lock:
            ok, message, entries = self.alarm_book.acknowledge(
                alarm_id, self.state["sim_time_s"], time.time()
            )
            self._acks += entries
            self._p_misc.append(("acked", None))  # the next flush sends the new states
        return ok, message


def _axes(err: np.ndarray, sigma: np.ndarray, other: np.ndarray) -> list[float | None]:
    """Per-axis plot values (mrad, body): error vs truth x, y, z, 1σ x, y, z, and the
    onboard comparison x, y, z; None where a value is unknown."""
    return [None if np.isnan(v) else round(float(v) * MRAD, 6) for v in (*err, *sigma, *other)]
