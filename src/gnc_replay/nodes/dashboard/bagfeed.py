"""What the dashboard takes from the played bag itself rather than through DDS.

The truth, the onboard attitude and the raw telemetry pages are the bag's own records
(the player publishes the bag's bytes unchanged), so the live node reads them from the
bag the player names, in a child process (``python -m gnc_replay.nodes.dashboard.bagfeed
BAG...``, its result pickled on stdout): the reading and decoding then cost the graph's
process neither callbacks nor interpreter time. :class:`RawRelease` hands the raw samples
to the page only as the replay reaches their stamps, so a live page shows what has been
played so far (each value's age against the sim time) and a paused one stands still.
``gnc-replay dashboard OUTDIR`` (:mod:`.review`) reads the same :class:`BagFeed` in
process. No ROS here: the bag goes through the project's reader and typestore.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay.nodes.dashboard.telemetry import RawTelemetry, onboard_quaternion

NS = 1_000_000_000
#: The bag topics read besides the truth, with their types.
TYPES = {
    "/iru/rates": "gnc_msgs/msg/IruPacket",
    "/sru/attitude": "gnc_msgs/msg/SruFix",
    "/thrusters/pulses": "gnc_msgs/msg/ThrusterPulses",
    "/accel/counts": "gnc_msgs/msg/AccelCounts",
    "/aacs/attitude": "gnc_msgs/msg/OnboardAttitude",
    "/aacs/mode": "gnc_msgs/msg/AacsMode",
}
#: Raw pages of continuous streams: a page update takes at most this many of their
#: samples (spread over the sim time it covers, the latest always); the event pages
#: (thrusters, accelerometer) take every message, as their per-thruster tables need.
STREAM_PAGES = ("iru", "sru", "onboard")
STREAM_ROWS_PER_UPDATE = 10
NO_PAGES = "--no-pages"


@dataclass
class BagFeed:
    """A bag's truth, onboard attitude, mode/SRU states and raw page samples.

    Attributes:
        truth_t: truth stamps (ns, sorted); truth_q: (N, 4) q x, y, z, w J2000→body.
        truth_dv: event id → true ΔV (m/s, ICRF).
        has_truth: the bag holds truth (attitude or ΔV).
        onboard: (stamp ns, q x, y, z, w J2000→body) of each /aacs/attitude, bag order.
        raw: raw page → every message's sample ``[t_s, {name: value}]`` (sorted by t;
            running totals counted in bag order).
        states: ``("mode", view)`` of each /aacs/mode and ``("sru", (t_ns, state,
            valid))`` of each SRU star-ID change, in bag order.
        span: [first, last] record time of the bags (UTC POSIX s), [] when empty.
        notes: what could not be read (each a sentence).
    """

    truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    truth_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    truth_dv: dict[str, np.ndarray] = field(default_factory=dict)
    has_truth: bool = False
    onboard: list[tuple[int, tuple[float, float, float, float]]] = field(default_factory=list)
    raw: dict[str, list[list[Any]]] = field(default_factory=dict)
    states: list[tuple[str, Any]] = field(default_factory=list)
    span: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def read_feed(bags: Sequence[Path], pages: bool = True) -> BagFeed:
    """Read the bags' truth and (``pages``) their states, raw telemetry and onboard attitude.

    A bag that cannot be opened adds a note; damaged records are left out.
    """
    feed = read_truth_part(bags)
    if pages:
        read_states(bags, feed)
        read_pages_part(bags, feed)
    return feed


def read_states(bags: Sequence[Path], feed: BagFeed) -> None:
    """The ``states`` of ``feed``: each /aacs/mode, and each SRU star-ID change (read off
    the CDR bytes without decoding the rest), in bag order."""
    from gnc_replay.errors import BagError
    from gnc_replay.io.bag import Bag
    from gnc_replay.io.bags import typestore
    from gnc_replay.nodes.dashboard.conversions import dashboard_mode, dashboard_sru_state_raw

    store = typestore()
    last: tuple[int, bool] | None = None
    for bag in bags:
        try:
            opened = Bag.open(Path(bag))
        except BagError:
            continue  # noted with the truth
        for m in opened.messages(topics=("/aacs/mode", "/sru/attitude")):
            try:
                if m.topic == "/aacs/mode":
                    msg: Any = store.deserialize_cdr(m.data, TYPES[m.topic])
                    feed.states.append(("mode", dashboard_mode(msg)))  # the live node's view
                    continue
                t_ns, *state = dashboard_sru_state_raw(m.data)
            except Exception:  # SampleRejected, a damaged record: one state fewer
                continue
            if tuple(state) != last:
                last = (state[0], bool(state[1]))
                feed.states.append(("sru", (t_ns, *last)))


def read_truth_part(bags: Sequence[Path]) -> BagFeed:
    """The truth fields of :class:`BagFeed` (and the notes of bags that cannot be opened)."""
    from gnc_replay.errors import BagError
    from gnc_replay.io.truth import read_truth

    feed = BagFeed()
    stamps, quats = [], []
    for bag in bags:
        try:
            truth = read_truth(Path(bag))
        except BagError as exc:
            feed.notes.append(f"the bag {bag} could not be read ({exc})")
            continue
        feed.has_truth |= bool(truth.has_attitude or truth.dv_icrf)
        stamps.append(truth.stamp_ns)
        quats.append(truth.attitude)
        feed.truth_dv.update(truth.dv_icrf)
    if stamps:
        t, q = np.concatenate(stamps), np.concatenate(quats)
        order = np.argsort(t, kind="stable")
        feed.truth_t, feed.truth_q = t[order], q[order]
    return feed


def read_pages_part(bags: Sequence[Path], feed: BagFeed) -> None:
    """Fill the raw samples, onboard attitude and span of ``feed``."""
    from gnc_replay.errors import BagError
    from gnc_replay.io.bag import Bag

    raw = RawTelemetry()
    for bag in bags:
        try:
            opened = Bag.open(Path(bag))
        except BagError:
            continue  # noted with the truth
        _read_records(opened, feed, raw)
    for rows in feed.raw.values():
        rows.sort(key=lambda r: r[0])


def _read_records(opened: Any, feed: BagFeed, raw: RawTelemetry) -> None:
    from gnc_replay.io.bags import typestore

    store = typestore()
    for m in opened.messages(topics={k: v for k, v in TYPES.items() if k != "/aacs/mode"}):
        try:
            msg: Any = store.deserialize_cdr(m.data, TYPES[m.topic])
        except Exception:  # a damaged record: one value fewer on the page
            continue
        t = m.timestamp / NS
        feed.span = [t] if not feed.span else [feed.span[0], t]
        if m.topic == "/aacs/attitude":
            feed.onboard.append(onboard_quaternion(msg))
        sample = raw.sample(m.topic, msg)  # every message: the totals count each one
        if sample is not None:
            feed.raw.setdefault(sample[0], []).append(sample[1])


#: The fields the child sends first (the truth), and then (the pages) when asked.
TRUTH_FIELDS = ("truth_t", "truth_q", "truth_dv", "has_truth", "notes", "states")
PAGE_FIELDS = ("onboard", "raw", "span")


def read_feed_in_child(
    bags: Sequence[str],
    pages: bool = True,
    on_truth: Callable[[BagFeed], None] | None = None,
    timeout_s: float = 600.0,
) -> BagFeed:
    """:func:`read_feed` in a child process (this module run as a script).

    The child sends the truth and states first, then the pages: ``on_truth`` gets the feed
    with its truth and states as soon as those have come.

    Raises:
        RuntimeError: the child failed, or took longer than ``timeout_s`` to finish.
    """
    cmd = [sys.executable, "-m", "gnc_replay.nodes.dashboard.bagfeed", *bags]
    if not pages:
        cmd.append(NO_PAGES)
    what = ", ".join(bags)
    with (
        tempfile.TemporaryFile() as errors,
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=errors) as proc,
    ):
        if proc.stdout is None:  # never: stdout is a pipe
            raise RuntimeError(f"reading {what}: no pipe")
        try:
            feed = BagFeed(**_fields(pickle.load(proc.stdout), TRUTH_FIELDS))
            if on_truth is not None:
                on_truth(feed)
            if pages:
                for name, value in _fields(pickle.load(proc.stdout), PAGE_FIELDS).items():
                    setattr(feed, name, value)
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired as exc:
            proc.kill()
            raise RuntimeError(f"reading {what} took over {timeout_s:.0f} s") from exc
        except (EOFError, pickle.UnpicklingError, ValueError) as exc:
            proc.kill()
            proc.wait()
            errors.seek(0)
            tail = errors.read().decode(errors="replace")
            last = tail.strip().splitlines()[-1:] or [str(exc)]
            raise RuntimeError(f"reading {what} failed: {last[0]}") from exc
    return feed


def _fields(got: Any, names: tuple[str, ...]) -> dict[str, Any]:
    """The child's dict of fields ``names``; ValueError when it is something else."""
    if not isinstance(got, dict) or set(got) != set(names):
        raise ValueError("not the fields of a bag feed")
    return got


def state_time_ns(entry: tuple[str, Any]) -> int:
    """Stamp (ns) of a ``states`` entry of :class:`BagFeed`."""
    kind, item = entry
    return int(item["t_ns"]) if kind == "mode" else int(item[0])


class StateRelease:
    """The bag's mode and SRU states, handed to the model as the replay reaches them
    (in time order; a seek back does not hand them out again)."""

    def __init__(self, states: list[tuple[str, Any]]) -> None:
        self.states = sorted(states, key=state_time_ns)
        self.t = np.array([state_time_ns(e) for e in self.states], dtype=np.int64)
        self.next = 0

    def until(self, now_ns: int) -> list[tuple[str, Any]]:
        end = max(self.next, int(np.searchsorted(self.t, now_ns, side="right")))
        out, self.next = self.states[self.next : end], end
        return out


class RawRelease:
    """The bag's raw samples, handed to the page as the replay's sim time reaches them.

    :meth:`until` returns, per page, the samples stamped after those already handed out
    and at or before ``now``: every one for the event pages, at most
    :data:`STREAM_ROWS_PER_UPDATE` (the latest always) for the streams. When ``now`` goes
    back (a seek back), the page gets the latest sample at or before it and goes on from
    there (the page starts over at an earlier stamp, as with live messages).
    """

    def __init__(self, raw: dict[str, list[list[Any]]]) -> None:
        self.rows = raw
        self.t = {page: np.array([r[0] for r in rows], dtype=float) for page, rows in raw.items()}
        self.next = dict.fromkeys(raw, 0)

    def until(self, now_s: float) -> dict[str, list[list[Any]]]:
        out: dict[str, list[list[Any]]] = {}
        for page, t in self.t.items():
            end = int(np.searchsorted(t, now_s, side="right"))
            start = self.next[page]
            if end < start:
                start = max(0, end - 1)
            self.next[page] = end
            if end <= start:
                continue
            index: Any = range(start, end)
            if page in STREAM_PAGES and end - start > STREAM_ROWS_PER_UPDATE:
                index = np.unique(np.linspace(start, end - 1, STREAM_ROWS_PER_UPDATE).round())
            rows = self.rows[page]
            out[page] = [rows[int(i)] for i in index]
        return out


def main(argv: list[str] | None = None) -> int:
    """Read the bags named on the command line (``--no-pages``: the truth only); pickle the
    truth fields of the :class:`BagFeed` to stdout, then (unless ``--no-pages``) the rest.

    The fields go as a dict, not the object: run as a script, this module's classes are
    ``__main__``'s.
    """
    args = sys.argv[1:] if argv is None else argv
    bags = [Path(p) for p in args if p != NO_PAGES]
    out = sys.stdout.buffer
    feed = read_truth_part(bags)
    if NO_PAGES not in args:
        read_states(bags, feed)
    pickle.dump({k: getattr(feed, k) for k in TRUTH_FIELDS}, out, pickle.HIGHEST_PROTOCOL)
    out.flush()
    if NO_PAGES not in args:
        read_pages_part(bags, feed)
        pickle.dump({k: getattr(feed, k) for k in PAGE_FIELDS}, out, pickle.HIGHEST_PROTOCOL)
        out.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
