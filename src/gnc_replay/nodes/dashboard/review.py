"""A finished run on the dashboard page: its products (and its bag) loaded into a model.

``gnc-replay dashboard OUTDIR`` and ``run --dashboard --serve-after`` serve this: the same
page and the same JSON as the live node, from what the run wrote, with the whole time range:

* ``attitude/history.csv`` (+ ``history.json``'s segments): the EKF's estimates and 1σ;
* ``attitude/<suspend>.csv`` / ``.json``: each suspend's corrected history and its fit;
* ``dv/dv_events.json``: the ΔV events; ``summary.json``: the bag's path;
* the bag itself, when the summary names it and it is readable from here: the truth
  (error per axis), the onboard attitude (onboard − EKF, corrected − onboard), the SRU
  and AACS states (timeline) and the raw telemetry pages.

Reading needs no ROS graph (no rclpy here; the bag goes through the project's reader).
"""

from __future__ import annotations

import csv
import json
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay import config
from gnc_replay.core.reacq.config import Method
from gnc_replay.errors import ConfigError
from gnc_replay.nodes.dashboard.bagfeed import read_feed
from gnc_replay.nodes.dashboard.dvlive import sigma_magnitude_m_s
from gnc_replay.nodes.dashboard.model import NS, RAW_POINTS, DashboardModel

#: ΔV kinds of the products → ``gnc_msgs/DeltaVEvent.kind``.
DV_KIND_CODES = {"main_engine_maneuver": 0, "rcs_maneuver": 1, "wheel_bias": 2, "other_rcs": 3}


@dataclass
class Review:
    """What the dashboard's server needs, for a finished run: a model, no controls.

    Attributes:
        unit: the unit directory reviewed (``OUTDIR/<bag>``).
        model: the page's data, complete (nothing streams in).
        notes: what could not be loaded (each a sentence), also logged.
    """

    unit: Path
    model: DashboardModel
    notes: list[str] = field(default_factory=list)

    def control(self, action: str, body: dict[str, Any]) -> tuple[bool, str]:
        """Replay controls have nothing to act on: the run is finished."""
        if action not in ("pause", "resume", "rate", "seek"):
            raise KeyError(action)
        return False, f"reviewing a finished run ({self.unit}): no player to {action}"


def find_unit(outdir: Path, unit: str | None = None) -> Path:
    """The unit directory to review: ``outdir`` itself when it holds a ``manifest.json``,
    else its child ``unit`` (or its only unit).

    Raises:
        ConfigError: when there is no such run, or several units and none named.
    """
    if not outdir.is_dir():
        raise ConfigError(f"no such output directory: {outdir}")
    if unit is None and (outdir / "manifest.json").is_file():
        return outdir
    units = sorted(p.name for p in outdir.iterdir() if (p / "manifest.json").is_file())
    if unit is not None:
        if unit not in units:
            raise ConfigError(
                f"{outdir} has no unit {unit!r} (units: {', '.join(units) or 'none'})"
            )
        return outdir / unit
    if len(units) == 1:
        return outdir / units[0]
    if not units:
        raise ConfigError(f"{outdir} holds no finished run (no manifest.json in it or below)")
    raise ConfigError(f"{outdir} holds {len(units)} units ({', '.join(units)}): name one (--unit)")


def review_config(points: int = 10_000_000) -> dict[str, Any]:
    """The dashboard's settings (``config/dashboard.yaml``) for a review: nothing waits for
    truth, every corrected sample up to ``points`` is kept."""
    cfg = dict(config.load_yaml("dashboard.yaml")["dashboard"]["ros__parameters"])
    cfg.update(
        history_points=points,
        corrected_points_per_chunk=points,
        truth_wait_s=0.0,
        truth_history_limit=points,
    )
    return cfg


def load_review(unit: Path, with_bag: bool = True) -> Review:
    """Load one unit directory's products (and its bag, ``with_bag``) into a review.

    Raises:
        ConfigError: when ``unit`` holds no ``summary.json`` readable as JSON.
    """
    try:
        summary = json.loads((unit / "summary.json").read_text())["summary"]
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{unit}: not a finished run's products ({exc})") from exc
    review = Review(unit, DashboardModel(review_config()))
    model = review.model
    bag = _bag_path(unit, summary)
    span: list[float] = []
    if with_bag and bag is not None:
        span = _load_bag(bag, model, review.notes)
    elif with_bag:
        review.notes.append("the bag is not readable from here: no truth, onboard or raw pages")
    rows, gyro = _history(unit / "attitude")
    for item in rows:
        model.add_estimate(item)
    model.flush()  # the estimates' EKF lane first: the corrected spans go in after it
    for start_ns, end_ns in gyro:
        model.add("lane", ("ekf", start_ns, "gyro-only"))
        model.add("lane", ("ekf", end_ns, "star-aided"))
    for suspend in summary.get("suspends", []):
        _suspend(unit / "attitude", suspend, model, review.notes)
    for event in _dv_events(unit / "dv" / "dv_events.json"):
        model.add("dv", event)
    times = [*span, *(r[0] / NS for r in rows[:1] + rows[-1:])]
    if times:
        start, end = min(times), max(times)
        model.add("clock", round(end * NS))
        model.add("playback", _finished(start, end, str(bag or summary.get("bag", ""))))
    for _ in range(3):  # what waited for truth in the first flush comes in the next ones
        model.flush()
    model.state["review"] = {"unit": str(unit), "bag": str(bag or ""), "notes": review.notes}
    return review


def _bag_path(unit: Path, summary: dict[str, Any]) -> Path | None:
    """The bag named by the summary (or the manifest's inputs), if it exists from here."""
    names = [summary.get("bag")]
    try:
        manifest = json.loads((unit / "manifest.json").read_text())
        names += [p for p in manifest.get("inputs", {}) if not p.endswith((".yaml", ".yml"))]
    except (OSError, ValueError, AttributeError):
        pass
    for name in names:
        if name and Path(name).exists():
            return Path(name)
    return None


def _finished(start: float, end: float, bag: str) -> dict[str, Any]:
    """A player state for the page: finished, spanning the whole run (UTC POSIX s)."""
    return {
        "state": 3,
        "rate": 0.0,
        "position_s": end,
        "start_s": start,
        "end_s": end,
        "messages_sent": 0,
        "messages_total": 0,
        "bag": bag,
    }


def _csv_rows(path: Path) -> np.ndarray:
    """An attitude CSV (t, qx, qy, qz, qw, sigma_x, sigma_y, sigma_z) as an (N, 8) array."""
    with path.open(newline="") as f:
        reader = csv.reader(line for line in f if not line.startswith("#"))
        next(reader, None)
        data = [[float(v) for v in row[:8]] for row in reader if len(row) >= 8]
    return np.array(data, dtype=np.float64).reshape(-1, 8)


def _history(attitude: Path) -> tuple[list[Any], list[tuple[int, int]]]:
    """The continuous history's EKF segments as estimate items (t_ns, q, 1σ, mode, tsf),
    and the spans (ns) where it holds a suspend's corrected history instead (gyro-only)."""
    path = attitude / "history.csv"
    if not path.is_file():
        return [], []
    rows = _csv_rows(path)
    try:
        segments = json.loads((attitude / "history.json").read_text()).get("segments", [])
    except (OSError, ValueError):
        segments = []
    stamps = np.round(rows[:, 0] * NS).astype(np.int64)
    keep = np.ones(rows.shape[0], dtype=bool)
    mode = np.zeros(rows.shape[0], dtype=np.int64)
    since = np.zeros(rows.shape[0])
    gyro: list[tuple[int, int]] = []
    for seg in segments:
        inside = (stamps >= seg["start_ns"]) & (stamps <= seg["end_ns"])
        name = str(seg.get("segment_id", ""))
        if name.startswith("CORRECTED"):
            keep &= ~inside  # shown as the suspend's corrected history
            gyro.append((int(seg["start_ns"]), int(seg["end_ns"])))
        elif "GYRO" in name:
            mode[inside] = 1
            since[inside] = (stamps[inside] - seg["start_ns"]) / NS
    items = [
        (int(stamps[k]), tuple(rows[k, 1:5]), tuple(rows[k, 5:8]), int(mode[k]), float(since[k]))
        for k in np.flatnonzero(keep)
    ]
    return items, gyro


def _suspend(attitude: Path, s: dict[str, Any], model: DashboardModel, notes: list[str]) -> None:
    """One suspend's reacquisition row, fit and corrected history."""
    sid = str(s.get("rev") or s.get("suspend_id"))
    err = [float(v) for v in s.get("reacq_error_body_rad") or [0.0, 0.0, 0.0]]
    model.add(
        "reacq",
        {
            "suspend_id": sid,
            "start_s": s.get("start"),
            "end_s": s.get("end"),
            "duration_s": s.get("duration_s"),
            "error_body_rad": err,
            "sigma_body_rad": s.get("reacq_sigma_body_rad"),
        },
    )
    method = str(s.get("method", ""))
    model.add(
        "fit",
        {
            "suspend_id": sid,
            "suspend_ended": bool(s.get("suspend_ended", True)),
            "method": Method[method.upper()].value if method.upper() in Method.__members__ else -1,
            "source": "products",
            "scale_factors": s.get("scale_factors"),
            "drift_rate_j2000_rad_s": s.get("drift_rate_j2000_rad_s"),
            "fit_residual_rad": s.get("fit_residual_rad"),
            "random_walk_rad": s.get("random_walk_contribution_rad"),
            "total_rotation_rad": s.get("total_rotation_rad"),
        },
    )
    path = attitude / f"{sid}.csv"
    if not path.is_file():
        notes.append(f"{sid}: no corrected history ({path.name} missing)")
        return
    rows = _csv_rows(path)
    stamps = np.round(rows[:, 0] * NS).astype(np.int64)
    model.add_corrected((sid, stamps, rows[:, 1:5], rows[:, 5:8]))


def _dv_events(path: Path) -> list[dict[str, Any]]:
    """``dv_events.json`` as the page's ΔV rows (the live ``/dv/event`` view's keys)."""
    try:
        events = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    out = []
    for ev in events:
        cov = ev.get("covariance_icrf_m2_s2") or []
        out.append(
            {
                "event_id": ev["event_id"],
                "kind": DV_KIND_CODES.get(ev.get("kind"), ev.get("kind")),
                "start_s": ev["start_ns"] / NS,
                "end_s": ev["end_ns"] / NS,
                "dv_icrf_m_s": ev["dv_icrf_m_s"],
                "magnitude_m_s": ev.get("magnitude_m_s"),
                "ra_deg": ev.get("ra_deg"),
                "dec_deg": ev.get("dec_deg"),
                "sigma_icrf_m_s": [max(cov[i], 0.0) ** 0.5 for i in (0, 4, 8)]
                if len(cov) == 9
                else None,
                "sigma_magnitude_m_s": sigma_magnitude_m_s(ev["dv_icrf_m_s"], cov),
                "components": [
                    {
                        "name": c["name"],
                        "source": c.get("source"),
                        "magnitude_m_s": c.get("magnitude_m_s"),
                    }
                    for c in ev.get("components", [])
                ],
                "source": ev.get("source", ""),
                "flagged": bool(ev.get("flagged")),
                "flag_reason": ev.get("flag_reason", ""),
            }
        )
    return out


def _load_bag(bag: Path, model: DashboardModel, notes: list[str]) -> list[float]:
    """Truth, onboard attitude, timeline states and raw pages from the bag; its span (s)."""
    feed = read_feed([bag])
    notes.extend(feed.notes)
    if feed.has_truth:
        model.add("truth_bag", (feed.truth_t, feed.truth_q, feed.truth_dv))
    for kind, item in feed.states:
        model.add(kind, item)
    for page, rows in feed.raw.items():
        for sample in rows[:: max(1, -(-len(rows) // RAW_POINTS))]:
            model.add("raw", (page, sample))
    if feed.onboard:
        model.add("onboard", feed.onboard)
    return feed.span


def serve(review: Review, host: str, port: int, say: str = "") -> int:
    """Serve ``review`` on ``host:port`` until SIGINT or SIGTERM; print the URL once.

    Args:
        say: the line to print (``{url}`` is replaced); default: a line naming the unit.

    Returns:
        The signal's number (0 when the server stopped otherwise).
    """
    from gnc_replay.nodes.dashboard.server import start_server
    from gnc_replay.nodes.webguard import url_host

    server = start_server(review, host, port)
    url = f"http://{url_host(host)}:{server.server_address[1]}/"
    got: list[int] = []
    stop = threading.Event()

    def handler(signum: int, _frame: Any) -> None:
        got.append(signum)
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    thread = threading.Thread(target=server.serve_forever, name="dashboard-review", daemon=True)
    thread.start()
    for note in review.notes:
        print(f"gnc-replay dashboard: {note}", file=sys.stderr)
    text = say or f"gnc-replay dashboard: reviewing {review.unit} on {{url}} (Ctrl-C ends)"
    print(text.replace("{url}", url), file=sys.stderr, flush=True)
    try:
        stop.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        review.model.close()
        server.shutdown()
        server.server_close()
        thread.join(timeout=5.0)
    return got[0] if got else 0
