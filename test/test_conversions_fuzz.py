"""Property tests: random field values at every conversion and core entry point.

Nothing may raise outside the project's own errors (:mod:`gnc_replay.errors`): a hostile
value is rejected with a :class:`~gnc_replay.errors.GncReplayError` naming where, or
handled. RuntimeWarnings from gnc_replay count as failures (pyproject filterwarnings).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gnc_replay.core import dv, frames, mekf, reacq
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import GncReplayError
from gnc_replay.io.propulsion_config import load_propulsion_config

pytestmark = pytest.mark.ros  # the conversions need the built gnc_msgs

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
#: Floats a damaged bag can hold: anything, with the edges made likely.
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e-300, 1e308, -1e308, math.nan, math.inf]),
    st.floats(-2.0, 2.0),
)
U8 = st.integers(0, 255)
U64 = st.integers(0, 2**64 - 1)
I64 = st.integers(-(2**63), 2**63 - 1)
SEC = st.integers(-(2**31), 2**31 - 1)
NSEC = st.integers(0, 2**32 - 1)


def _project_errors_only(fn: Callable[[], Any]) -> None:
    with contextlib.suppress(GncReplayError):
        fn()


def _stamp(msg: Any, sec: int, nsec: int) -> None:
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nsec


def _quat(msg_q: Any, q: list[float]) -> None:
    msg_q.x, msg_q.y, msg_q.z, msg_q.w = q


# --- conversions ------------------------------------------------------------------------


@SETTINGS
@given(
    sec=SEC,
    nsec=NSEC,
    seq=U64,
    dt=FLOATS,
    n=st.integers(0, 5),
    extra=st.integers(-2, 2),
    values=st.lists(FLOATS, min_size=40, max_size=40),
    stamps=st.lists(I64, min_size=8, max_size=8),
)
def test_iru_from_msg(
    sec: int,
    nsec: int,
    seq: int,
    dt: float,
    n: int,
    extra: int,
    values: list[float],
    stamps: list[int],
) -> None:
    from gnc_msgs.msg import IruPacket

    from gnc_replay.nodes import msgs as cv

    msg = IruPacket()
    _stamp(msg, sec, nsec)
    msg.seq = seq
    msg.sample_interval = dt
    msg.stamp_ns = stamps[:n]
    msg.rate = values[: max(0, 3 * n + extra)]
    msg.delta_angle = values[20 : 20 + 3 * n]
    _project_errors_only(lambda: cv.iru_from_msg(msg))


@SETTINGS
@given(
    sec=SEC,
    nsec=NSEC,
    state=U8,
    valid=st.booleans(),
    q=st.lists(FLOATS, min_size=4, max_size=4),
    sigma=st.lists(FLOATS, min_size=3, max_size=3),
)
def test_sru_from_msg(
    sec: int, nsec: int, state: int, valid: bool, q: list[float], sigma: list[float]
) -> None:
    from gnc_msgs.msg import SruFix

    from gnc_replay.nodes import msgs as cv

    msg = SruFix()
    _stamp(msg, sec, nsec)
    msg.sid_state = state
    msg.valid = valid
    _quat(msg.attitude, q)
    msg.sigma = np.array(sigma)
    _project_errors_only(lambda: cv.sru_from_msg(msg))


@SETTINGS
@given(
    mode=U8, q=st.lists(FLOATS, min_size=4, max_size=4), r=st.lists(FLOATS, min_size=3, max_size=3)
)
def test_onboard_from_msg(mode: int, q: list[float], r: list[float]) -> None:
    from gnc_msgs.msg import OnboardAttitude

    from gnc_replay.nodes import msgs as cv

    msg = OnboardAttitude()
    msg.mode = mode
    _quat(msg.attitude, q)
    msg.rate.x, msg.rate.y, msg.rate.z = r
    _project_errors_only(lambda: cv.onboard_from_msg(msg))


@SETTINGS
@given(
    interval=FLOATS,
    ids=st.lists(U8, max_size=6),
    on=st.lists(FLOATS, max_size=6),
)
def test_pulses_from_msg(interval: float, ids: list[int], on: list[float]) -> None:
    from gnc_msgs.msg import ThrusterPulses

    from gnc_replay.nodes import msgs as cv

    msg = ThrusterPulses()
    msg.interval = interval
    msg.thruster_ids = ids
    msg.on_time = on
    _project_errors_only(lambda: cv.pulses_from_msg(msg))


@SETTINGS
@given(
    values=st.lists(FLOATS, min_size=8, max_size=8),
    dn=I64,
    engine=st.booleans(),
)
def test_accel_from_msg(values: list[float], dn: int, engine: bool) -> None:
    from gnc_msgs.msg import AccelCounts

    from gnc_replay.nodes import msgs as cv

    msg = AccelCounts()
    msg.interval, msg.z_pre_aim, msg.delta_z = values[:3]
    msg.gimbal_angle = np.array(values[3:5])
    msg.thrust_direction.x, msg.thrust_direction.y, msg.thrust_direction.z = values[5:8]
    msg.delta_v_dn = dn
    msg.engine_on = engine
    _project_errors_only(lambda: cv.accel_from_msg(msg))


@SETTINGS
@given(
    control=U8,
    phase=U8,
    valid=st.booleans(),
    dvv=st.lists(FLOATS, min_size=3, max_size=3),
    event=st.text(max_size=8),
)
def test_mode_from_msg(control: int, phase: int, valid: bool, dvv: list[float], event: str) -> None:
    from gnc_msgs.msg import AacsMode

    from gnc_replay.nodes import msgs as cv

    msg = AacsMode()
    msg.control_mode, msg.phase = control, phase
    msg.commanded_dv_valid = valid
    msg.commanded_dv.x, msg.commanded_dv.y, msg.commanded_dv.z = dvv
    msg.event_id = event
    _project_errors_only(lambda: cv.mode_from_msg(msg))


@SETTINGS
@given(
    mode=U8,
    q=st.lists(FLOATS, min_size=4, max_size=4),
    values=st.lists(FLOATS, min_size=12, max_size=12),
    ncov=st.integers(0, 40),
)
def test_estimate_from_msg(mode: int, q: list[float], values: list[float], ncov: int) -> None:
    from gnc_msgs.msg import AttitudeEstimate

    from gnc_replay.nodes import msgs as cv

    msg = AttitudeEstimate()
    fields = msg.get_fields_and_field_types()
    msg.mode = mode
    _quat(msg.attitude, q)
    if "covariance" in fields:
        msg.covariance = (values * 4)[:ncov]
    _project_errors_only(lambda: cv.estimate_from_msg(msg))


@SETTINGS
@given(values=st.lists(FLOATS, min_size=12, max_size=12), sec=SEC, nsec=NSEC)
def test_reacquisition_from_msg(values: list[float], sec: int, nsec: int) -> None:
    from gnc_msgs.msg import ReacquisitionEvent

    from gnc_replay.nodes import msgs as cv

    msg = ReacquisitionEvent()
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if kind == "geometry_msgs/Vector3":
            value.x, value.y, value.z = values[:3]
        elif kind == "geometry_msgs/Quaternion":
            _quat(value, values[3:7])
        elif kind.startswith("double["):
            setattr(msg, name, np.array((values * 3)[: len(getattr(msg, name))]))
        elif kind == "double":
            setattr(msg, name, values[7])
    _project_errors_only(lambda: cv.reacquisition_from_msg(msg))


# --- core -------------------------------------------------------------------------------

T0 = 1_494_874_800_000_000_000


@SETTINGS
@given(
    dt=FLOATS,
    rates=st.lists(FLOATS, min_size=12, max_size=12),
    steps=st.lists(st.integers(-(10**9), 10**10), min_size=4, max_size=4),
    q=st.lists(FLOATS, min_size=4, max_size=4),
    sigma=st.lists(FLOATS, min_size=3, max_size=3),
    state=st.sampled_from(list(tm.SidState)),
    valid=st.booleans(),
)
def test_mekf_add_iru_add_fix(
    dt: float,
    rates: list[float],
    steps: list[int],
    q: list[float],
    sigma: list[float],
    state: tm.SidState,
    valid: bool,
) -> None:
    f = mekf.Mekf()
    good = tm.IruSamples(
        stamp_ns=T0 + 125_000_000 * np.arange(1, 9, dtype=np.int64),
        rate=np.zeros((8, 3)),
        delta_angle=np.zeros((8, 3)),
        sample_interval=0.125,
    )
    fix = tm.SruFix(T0 + 10**9, tm.SidState.TRACKING, True, frames.identity(), np.full(3, 2e-5))
    stamps = T0 + 10**9 + np.cumsum(np.asarray(steps, dtype=np.int64))
    bad = tm.IruSamples(
        stamp_ns=stamps,
        rate=np.asarray(rates).reshape(4, 3),
        delta_angle=np.asarray(rates[::-1]).reshape(4, 3) * (dt if math.isfinite(dt) else 1.0),
        sample_interval=dt,
    )
    wild = tm.SruFix(int(stamps[-1]), state, valid, np.asarray(q), np.asarray(sigma))

    def run() -> None:
        f.add_iru(good)
        f.add_fix(fix)
        f.add_iru(bad)
        f.add_fix(wild)
        f.flush()

    _project_errors_only(run)


@SETTINGS
@given(
    delta=st.lists(FLOATS, min_size=6, max_size=6),
    q=st.lists(FLOATS, min_size=4, max_size=4),
    sigma=st.lists(FLOATS, min_size=3, max_size=3),
    end=st.integers(-(10**10), 10**12),
)
def test_reacq_pipeline(delta: list[float], q: list[float], sigma: list[float], end: int) -> None:
    p = reacq.ReacqPipeline(reacq.ReacqConfig())
    t = T0 + 125_000_000 * np.arange(1, 3, dtype=np.int64)

    def run() -> None:
        p.add_history(T0, frames.identity(), False)
        p.add_iru(t, np.asarray(delta).reshape(2, 3))
        p.add_history(int(t[-1]), np.asarray(q), True)
        p.add_fix(int(t[-1]), True, np.asarray(q), np.asarray(sigma))
        p.add_event("s", T0, T0 + end, np.asarray(q))
        p.advance(T0 + abs(end) + 10**12)
        p.flush()

    _project_errors_only(run)


@SETTINGS
@given(
    ids=st.lists(st.integers(-5, 300), min_size=1, max_size=5),
    on=st.lists(FLOATS, min_size=5, max_size=5),
    interval=FLOATS,
    accel=st.lists(FLOATS, min_size=6, max_size=6),
    dn=st.integers(-(10**6), 10**6),
)
def test_dv_compute_events(
    ids: list[int], on: list[float], interval: float, accel: list[float], dn: int
) -> None:
    config = load_propulsion_config()
    n = len(ids)
    t0 = T0 / 1e9
    pulses = dv.PulseTable.from_arrays(
        t0 + 0.125 * np.arange(n), np.asarray(ids), np.asarray(on[:n]), interval
    )
    acc_msgs = [
        tm.AccelCounts(
            stamp_ns=T0 + 250_000_000,
            interval=accel[0],
            delta_v_dn=dn,
            gimbal_angle=np.asarray(accel[1:3]),
            thrust_direction=np.asarray(accel[3:6]),
            z_pre_aim=accel[1],
            delta_z=accel[2],
            engine_on=True,
        )
    ]
    modes = [
        tm.AacsModeState(T0 - 10**9, tm.ControlMode.RCS, tm.Phase.BURN, "E", None, False),
        tm.AacsModeState(T0 + 10**10, tm.ControlMode.RWA, tm.Phase.NONE, "", None, False),
    ]

    def run() -> None:
        accel_table = dv.AccelTable.from_messages(acc_msgs)
        att = dv.AttitudeHistory.from_arrays(
            [t0 - 5.0, t0 + 20.0], np.stack([frames.identity(), frames.identity()])
        )
        dv.compute_events(modes, pulses, accel_table, att, config)

    _project_errors_only(run)


QUATS = st.lists(FLOATS, min_size=4, max_size=4)
VEC3 = st.lists(FLOATS, min_size=3, max_size=3)


@SETTINGS
@given(p=QUATS, q=QUATS, v=VEC3, angle=FLOATS, frac=FLOATS)
def test_frames(p: list[float], q: list[float], v: list[float], angle: float, frac: float) -> None:
    calls: list[Callable[[], Any]] = [
        lambda: frames.normalize(q),
        lambda: frames.multiply(p, q),
        lambda: frames.to_matrix(q),
        lambda: frames.from_matrix(np.outer(v, v)),
        lambda: frames.from_rotvec(v),
        lambda: frames.to_rotvec(q),
        lambda: frames.from_axis_angle(v, angle),
        lambda: frames.rotate_to_body(q, v),
        lambda: frames.attitude_error(p, q),
        lambda: frames.step(q, v),
        lambda: frames.integrate(q, np.asarray([v, v])),
        lambda: frames.slerp(p, q, frac),
        lambda: frames.normalize(p[:3]),  # wrong shape
    ]
    with np.errstate(all="ignore"):  # NaN in, NaN out is allowed; raising is not
        for call in calls:
            _project_errors_only(call)
