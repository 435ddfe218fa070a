"""``gnc-replay import TABLE.csv -o BAG``: telemetry tables into a bag.

One CSV file, one row per sample; the first field names the stream, the second is the
time (UTC POSIX seconds, decimal), the rest depend on the stream (units SI, body frame,
quaternions x y z w J2000 → body)::

    iru,  t, rate_x, rate_y, rate_z [, dtheta_x, dtheta_y, dtheta_z]
    sru,  t, qx, qy, qz, qw, sid_state          (tracking | suspended | reacquired)
    att,  t, qx, qy, qz, qw, mode               (star_aided | gyro_only | unknown)
    thr,  t, interval, id, on_time [, id, on_time ...]
    acc,  t, interval, dn, engine_on [, z_pre_aim, delta_z]
    mode, t, control, phase [, event_id]        (rwa|rcs|main_engine; AacsMode phase name)

Blank lines and lines starting with ``#`` are ignored; so is a header line whose first
field is ``stream``. A bad row (unparseable, NaN/inf, a quaternion whose norm differs from
1 by more than the tolerance, time not after the stream's previous kept row, unknown
stream) is reported with file and line and left out; the rest is imported. Quaternions
within the tolerance (default: the ``ekf`` node's ``quaternion_norm_tolerance``, the
quantisation bound of real telemetry derived in ``config/ekf.yaml``) are renormalised, and
the summary says how many were.
"""

from __future__ import annotations

import csv
import decimal
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay import config
from gnc_replay.core.telemetry import (
    ControlMode,
    OnboardMode,
    Phase,
    SidState,
    UnitNorm,
)
from gnc_replay.errors import ConfigError, InputError, SampleRejected
from gnc_replay.sim import params
from gnc_replay.sim.bagout import open_bag

STREAMS = ("iru", "sru", "att", "thr", "acc", "mode")
TOPIC = {
    "iru": ("/iru/rates", "gnc_msgs/msg/IruPacket"),
    "sru": ("/sru/attitude", "gnc_msgs/msg/SruFix"),
    "att": ("/aacs/attitude", "gnc_msgs/msg/OnboardAttitude"),
    "thr": ("/thrusters/pulses", "gnc_msgs/msg/ThrusterPulses"),
    "acc": ("/accel/counts", "gnc_msgs/msg/AccelCounts"),
    "mode": ("/aacs/mode", "gnc_msgs/msg/AacsMode"),
}


class BadRow(Exception):
    """A row that is left out (the message says why)."""


def default_quaternion_tolerance() -> float:
    """The ``ekf`` node's ``quaternion_norm_tolerance`` (config/ekf.yaml, derivation there).

    Raises:
        ConfigError: when the file has no such number.
    """
    try:
        value = config.load_yaml("ekf.yaml")["ekf"]["ros__parameters"]["quaternion_norm_tolerance"]
        return float(value)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"config/ekf.yaml: no quaternion_norm_tolerance ({exc})") from exc


@dataclass
class ImportReport:
    """Kept and dropped rows per stream, the problems (``file:line: reason``), and the
    quaternion rule with what it renormalised."""

    kept: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STREAMS, 0))
    dropped: dict[str, int] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    norm: UnitNorm = field(default_factory=UnitNorm)

    @property
    def kept_total(self) -> int:
        """Rows imported."""
        return sum(self.kept.values())

    @property
    def dropped_total(self) -> int:
        """Rows left out."""
        return sum(self.dropped.values())

    def summary(self) -> str:
        """One line per stream with rows."""
        names = [s for s in STREAMS if self.kept.get(s) or self.dropped.get(s)]
        names += [s for s in self.dropped if s not in STREAMS]
        lines = [
            f"{s}: kept {self.kept.get(s, 0)}, dropped {self.dropped.get(s, 0)}" for s in names
        ]
        lines.append(f"total: kept {self.kept_total}, dropped {self.dropped_total}")
        n = self.norm
        lines.append(
            f"quaternions renormalised: {n.renormalised} (| |q| - 1 | up to "
            f"{n.largest_offset:.3g}, tolerance {n.tolerance:.3g})"
        )
        return "\n".join(lines)


def _num(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise BadRow(f"{what} {text!r} is not a number") from exc
    if not math.isfinite(v):
        raise BadRow(f"{what} is {text}")
    return v


def _quat(fields: list[str], norm: UnitNorm) -> np.ndarray:
    if len(fields) < 4:
        raise BadRow("quaternion needs 4 values")
    q = np.array([_num(f, "quaternion component") for f in fields[:4]])
    try:
        return norm(q)
    except SampleRejected as exc:
        raise BadRow(str(exc)) from exc


def _enum(text: str, enum: Any, what: str) -> int:
    key = text.strip().upper()
    if key.isdigit():
        try:
            return int(enum(int(key)))
        except ValueError as exc:
            raise BadRow(f"{what} {text!r} unknown") from exc
    try:
        return int(enum[key])
    except KeyError as exc:
        raise BadRow(f"{what} {text!r} unknown") from exc


def _parse(stream: str, f: list[str], norm: UnitNorm) -> dict[str, Any]:
    if stream == "iru":
        if len(f) not in (3, 6):
            raise BadRow("iru needs 3 rates (and optionally 3 delta angles)")
        vals = [_num(x, "iru value") for x in f]
        return {"rate": vals[:3], "delta": vals[3:] if len(vals) == 6 else None}
    if stream in ("sru", "att"):
        if len(f) != 5:
            raise BadRow(f"{stream} needs qx qy qz qw and a state")
        q = _quat(f, norm)
        if stream == "sru":
            return {"q": q, "state": _enum(f[4], SidState, "sid_state")}
        return {"q": q, "mode": _enum(f[4], OnboardMode, "mode")}
    if stream == "thr":
        if len(f) < 3 or len(f) % 2 != 1:
            raise BadRow("thr needs interval then id,on_time pairs")
        interval = _num(f[0], "interval")
        ids, on = [], []
        for i in range(1, len(f), 2):
            tid = _num(f[i], "thruster id")
            if tid != int(tid) or not 1 <= tid <= 255:
                raise BadRow(f"thruster id {f[i]!r} invalid")
            w = _num(f[i + 1], "on_time")
            if w < 0.0 or w > interval + 1e-6:
                raise BadRow(f"on_time {w} outside [0, interval]")
            ids.append(int(tid))
            on.append(w)
        if interval <= 0.0:
            raise BadRow("interval must be positive")
        return {"interval": interval, "ids": ids, "on": on}
    if stream == "acc":
        if len(f) not in (3, 5):
            raise BadRow("acc needs interval, dn, engine_on (and optionally z_pre_aim, delta_z)")
        dn = _num(f[1], "dn")
        if dn != int(dn):
            raise BadRow(f"dn {f[1]!r} is not an integer")
        flag = f[2].strip().lower()
        if flag not in ("0", "1", "true", "false"):
            raise BadRow(f"engine_on {f[2]!r} is not 0/1")
        extra = [_num(x, "projection") for x in f[3:]]
        return {
            "interval": _num(f[0], "interval"),
            "dn": int(dn),
            "on": flag in ("1", "true"),
            "z": extra[0] if extra else 0.0,
            "dz": extra[1] if extra else 0.0,
        }
    if len(f) not in (2, 3):
        raise BadRow("mode needs control, phase and optionally an event id")
    control = {
        "rwa": ControlMode.RWA,
        "rcs": ControlMode.RCS,
        "main_engine": ControlMode.MAIN_ENGINE,
    }.get(f[0].strip().lower())
    if control is None:
        raise BadRow(f"control {f[0]!r} unknown")
    return {
        "control": int(control),
        "phase": _enum(f[1], Phase, "phase"),
        "event": f[2].strip() if len(f) == 3 else "",
    }


#: Field delimiters accepted, per line, in order of preference.
DELIMITERS = (",", ";", "\t")


def _split(line: str) -> list[str]:
    """One line's fields: delimited by ``,``, else ``;``, else tabs (tables pasted from
    several tools mix them line by line); quoting as in the csv module."""
    delimiter = next((d for d in DELIMITERS if d in line), ",")
    return next(csv.reader([line], delimiter=delimiter), [])


def read_table(
    path: Path, quaternion_tolerance: float | None = None
) -> tuple[dict[str, list[tuple[int, dict[str, Any]]]], ImportReport]:
    """Parse and validate the rows: ``{stream: [(stamp_ns, fields)]}`` and the report.

    Args:
        path: the table.
        quaternion_tolerance: largest accepted | |q| − 1 | (None:
            :func:`default_quaternion_tolerance`).

    Raises:
        InputError: when the file cannot be read.
        ConfigError: on a tolerance out of range.
    """
    if quaternion_tolerance is None:
        quaternion_tolerance = default_quaternion_tolerance()
    try:
        report = ImportReport(norm=UnitNorm(quaternion_tolerance))
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    rows: dict[str, list[tuple[int, dict[str, Any]]]] = {s: [] for s in STREAMS}
    last: dict[str, int] = {}
    try:
        # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the first field
        text = path.read_bytes().decode("utf-8-sig", errors="replace").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read {exc}", str(path)) from exc
    for lineno, fields in enumerate((_split(line) for line in text), start=1):
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        stream = fields[0].strip().lower()
        if stream == "stream":
            continue
        try:
            if stream not in STREAMS:
                raise BadRow(f"unknown stream {fields[0]!r}")
            if len(fields) < 2:
                raise BadRow("no time")
            _num(fields[1], "time")
            # exact decimal seconds -> ns (a float would lose the last digits)
            stamp = int(decimal.Decimal(fields[1].strip()) * 1_000_000_000)
            if stream in last and stamp <= last[stream]:
                raise BadRow(f"time {fields[1]} is not after the previous {stream} row")
            parsed = _parse(stream, [x.strip() for x in fields[2:]], report.norm)
        except BadRow as exc:
            report.problems.append(f"{path}:{lineno}: {exc}")
            report.dropped[stream] = report.dropped.get(stream, 0) + 1
            continue
        last[stream] = stamp
        rows[stream].append((stamp, parsed))
        report.kept[stream] += 1
    return rows, report


def import_csv(
    path: Path,
    output: Path,
    storage: str = "mcap",
    samples_per_packet: int = 8,
    quaternion_tolerance: float | None = None,
) -> ImportReport:
    """Import a telemetry table into a new bag (see the module doc); returns the report.

    ``quaternion_tolerance``: as :func:`read_table`.
    """
    rows, report = read_table(path, quaternion_tolerance)
    if report.kept_total == 0:
        return report
    sru_cfg = params.sensors_config()["sru"]
    sigma = [
        sru_cfg["roll_sigma_rad"],
        sru_cfg["cross_boresight_sigma_rad"],
        sru_cfg["cross_boresight_sigma_rad"],
    ]
    from gnc_replay.io.bags import typestore

    store = typestore()
    T = store.types

    def header(stamp: int) -> Any:
        sec, nsec = divmod(stamp, 1_000_000_000)
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="body"
        )

    quat, vec = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    out: list[tuple[int, str, Any, str]] = []
    iru = rows["iru"]
    if iru:
        stamps = np.array([s for s, _ in iru], dtype=np.int64)
        gaps = np.diff(stamps)
        dt_ns = int(np.median(gaps)) if gaps.size else 125_000_000
        breaks = set((np.flatnonzero(gaps > 1.5 * dt_ns) + 1).tolist())
        packet: list[int] = []
        seq = 0

        def flush() -> None:
            nonlocal seq
            if not packet:
                return
            dt_s = dt_ns / 1e9
            rate = np.array([iru[i][1]["rate"] for i in packet])
            delta = np.array(
                [
                    iru[i][1]["delta"]
                    if iru[i][1]["delta"] is not None
                    else np.asarray(iru[i][1]["rate"]) * dt_s
                    for i in packet
                ]
            )
            st = stamps[packet]
            out.append(
                (
                    int(st[-1]),
                    "iru",
                    T["gnc_msgs/msg/IruPacket"](
                        header=header(int(st[-1])),
                        seq=seq,
                        unit_id=1,
                        sample_interval=dt_s,
                        stamp_ns=st.copy(),
                        rate=rate.ravel().copy(),
                        delta_angle=delta.ravel().copy(),
                    ),
                    TOPIC["iru"][1],
                )
            )
            seq += 1
            packet.clear()

        for i in range(len(iru)):
            if i in breaks or len(packet) >= samples_per_packet:
                flush()
            packet.append(i)
        flush()
    for seq, (s, r) in enumerate(rows["sru"]):
        valid = r["state"] != int(SidState.SUSPENDED)
        q = r["q"]
        out.append(
            (
                s,
                "sru",
                T["gnc_msgs/msg/SruFix"](
                    header=header(s),
                    seq=seq,
                    unit_id=1,
                    sid_state=r["state"],
                    valid=valid,
                    attitude=quat(x=q[0], y=q[1], z=q[2], w=q[3]),
                    sigma=np.array(sigma if valid else [0.0, 0.0, 0.0]),
                    stars_identified=0,
                ),
                TOPIC["sru"][1],
            )
        )
    for seq, (s, r) in enumerate(rows["att"]):
        q = r["q"]
        out.append(
            (
                s,
                "att",
                T["gnc_msgs/msg/OnboardAttitude"](
                    header=header(s),
                    seq=seq,
                    attitude=quat(x=q[0], y=q[1], z=q[2], w=q[3]),
                    rate=vec(x=0.0, y=0.0, z=0.0),
                    mode=r["mode"],
                ),
                TOPIC["att"][1],
            )
        )
    for seq, (s, r) in enumerate(rows["thr"]):
        out.append(
            (
                s,
                "thr",
                T["gnc_msgs/msg/ThrusterPulses"](
                    header=header(s),
                    seq=seq,
                    interval=r["interval"],
                    thruster_ids=np.array(r["ids"], dtype=np.uint8),
                    on_time=np.array(r["on"]),
                ),
                TOPIC["thr"][1],
            )
        )
    for seq, (s, r) in enumerate(rows["acc"]):
        out.append(
            (
                s,
                "acc",
                T["gnc_msgs/msg/AccelCounts"](
                    header=header(s),
                    seq=seq,
                    interval=r["interval"],
                    delta_v_dn=r["dn"],
                    gimbal_angle=np.zeros(2),
                    thrust_direction=vec(x=0.0, y=0.0, z=-1.0),
                    z_pre_aim=r["z"],
                    delta_z=r["dz"],
                    engine_on=r["on"],
                ),
                TOPIC["acc"][1],
            )
        )
    for seq, (s, r) in enumerate(rows["mode"]):
        out.append(
            (
                s,
                "mode",
                T["gnc_msgs/msg/AacsMode"](
                    header=header(s),
                    seq=seq,
                    control_mode=r["control"],
                    phase=r["phase"],
                    event_id=r["event"],
                    commanded_dv=vec(x=0.0, y=0.0, z=0.0),
                    commanded_dv_valid=False,
                    gyro_calibration=False,
                ),
                TOPIC["mode"][1],
            )
        )
    out.sort(key=lambda e: (e[0], STREAMS.index(e[1])))
    with open_bag(Path(output), storage) as bag:
        for stream in STREAMS:
            if any(e[1] == stream for e in out):
                bag.add_topic(*TOPIC[stream])
        for stamp, stream, msg, _typ in out:
            bag.write(TOPIC[stream][0], stamp, msg)
        bag.set_metadata(
            {"gnc_replay.imported_from": path.name, "gnc_replay.import_summary": report.summary()}
        )
    return report
