"""Bags: determinism, contents, info, the hand-built CDR, truth consistency, maneuvers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from simcases import load_scenario

from gnc_replay.core import frames
from gnc_replay.io.bags import typestore
from gnc_replay.sim import bagout, scenario, simulate
from gnc_replay.sim.cli import main_args

SHORT = """
name: short_suspend
seed: 11
epoch_utc: "2017-05-02T07:00:00Z"
initial_attitude: {earth_ra_deg: 84.5, earth_dec_deg: 22.0, roll_deg: 10}
iru: {scale_factor_pct: [-0.003, 0.026, -0.027], drift_j2000_rad_s: [1.0e-8, 2.0e-8, 0.0]}
segments:
  - {kind: hold, duration_s: 120, control: rcs}
  - {kind: slew, axis: [1, 0, 0], angle_rad: 0.5, rate_rad_s: 3.0e-3, control: rcs}
  - {kind: hold, duration_s: 300}
suspends:
  - {id: s1, start_s: 60, duration_s: 400}
"""


def _short(seed: int | None = None) -> simulate.SimResult:
    scn = scenario.parse(yaml.safe_load(SHORT), SHORT, "short_suspend", "test")
    return simulate.run(scn, seed)


def _files(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_same_seed_same_bytes(tmp_path: Path, storage: str) -> None:
    for d, seed in (("a", None), ("b", None), ("c", 12)):
        bagout.write(_short(seed), tmp_path / d / "bag", storage)
    a, b, c = (_files(tmp_path / d / "bag") for d in "abc")
    assert a.keys() == b.keys()
    for name in a:
        assert a[name] == b[name], name
    data = next(n for n in a if n != "metadata.yaml")
    assert a[data] != c[data]


def test_bag_contents_and_truth(tmp_path: Path) -> None:
    res = _short()
    counts = bagout.write(res, tmp_path / "bag", "mcap")
    tl = res.timeline
    assert counts["/truth/attitude"] == tl.n + 1
    assert counts["/iru/rates"] == int(np.ceil(tl.n / 8))
    store = typestore()
    modes, sru, truth_q, dv_ids, doc = [], [], [], [], None
    with Reader(tmp_path / "bag") as reader:
        for conn, stamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/aacs/mode":
                modes.append(msg)
            elif conn.topic == "/sru/attitude":
                sru.append(msg)
            elif conn.topic == "/truth/attitude":
                truth_q.append(
                    (
                        stamp,
                        [msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w],
                    )
                )
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
            elif conn.topic == "/truth/dv":
                dv_ids.append(msg.header.frame_id)
            elif conn.topic == "/truth/iru_parameters":
                doc = json.loads(msg.data)
    q = np.array([v for _, v in truth_q])
    assert np.abs(q - res.q_true).max() < 1e-10
    # SRU: suspended status messages, then one REACQUIRED fix
    states = [m.sid_state for m in sru]
    assert states.count(2) == 1
    first_susp = states.index(1)
    assert all(not m.valid for m in sru[first_susp : states.index(2)])
    assert sru[states.index(2)].valid
    assert any(m.phase == 12 and m.event_id == "s1" for m in modes)
    assert set(dv_ids) <= {m.event_id for m in modes}
    assert doc is not None and doc["suspends"][0]["id"] == "s1"
    assert doc["iru"]["scale_factor"][2] == pytest.approx(-2.7e-4)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert custom["gnc_replay.seed"] == "11" and "segments" in custom["gnc_replay.scenario"]


def test_stamped_cdr_matches_typestore() -> None:
    store = typestore()
    T = store.types
    stamps = np.array([1_494_000_000_123_456_789, 1_494_000_001_000_000_000])
    vals = np.array([[0.1, -0.2, 0.3, 0.9], [0.0, 0.0, 0.0, 1.0]])
    raw = bagout._stamped_cdr(stamps, "body", vals)
    for s, v, r in zip(stamps, vals, raw, strict=True):
        sec, nsec = divmod(int(s), 10**9)
        msg = T["geometry_msgs/msg/QuaternionStamped"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="body"
            ),
            quaternion=T["geometry_msgs/msg/Quaternion"](x=v[0], y=v[1], z=v[2], w=v[3]),
        )
        assert bytes(store.serialize_cdr(msg, "geometry_msgs/msg/QuaternionStamped")) == r


def test_iru_measures_the_truth() -> None:
    """Integrating the true deltas gives the truth; the gyro-only integration of the IRU
    over the suspend ends where θ_true says; quantization carries its remainder."""
    res = _short()
    tl = res.timeline
    q_int = frames.integrate(res.q_true[0], res.phi_true)
    assert np.abs(frames.attitude_error(res.q_true, q_int)).max() < 1e-9
    counts = res.delta_meas / res.iru.quantum
    assert np.abs(counts - np.rint(counts)).max() < 1e-6
    sus = res.suspends[0]
    ka = sus.k_start - round(1.0 / tl.dt)
    gyro = frames.integrate(
        res.onboard.q[ka], res.delta_meas[ka : sus.k_reacq] - res.onboard.bias[ka] * tl.dt
    )
    assert np.allclose(gyro[-1], res.onboard.before_reacq[0], atol=1e-12)
    assert np.linalg.norm(sus.theta_true) > 1e-5


def test_info_prints_topics(tmp_path: Path) -> None:
    res = _short()
    bagout.write(res, tmp_path / "bag", "sqlite3")
    out = subprocess.run(
        [sys.executable, "-m", "gnc_replay.cli", "info", str(tmp_path / "bag")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "Storage id:        sqlite3" in out
    assert f"Duration:          {res.timeline.n * res.timeline.dt:.9f}s" in out
    assert f"| Type: geometry_msgs/msg/QuaternionStamped | Count: {res.timeline.n + 1} |" in out
    assert "gnc_msgs/msg/SruFix" in out
    assert main_args(["info", str(tmp_path / "missing")]) == 1


def test_rcs_tcm_dv() -> None:
    res = simulate.run(load_scenario("rcs_tcm_otm482", 2.0))
    tcm = next(d for d in res.dv if d.event_id == "OTM-482")
    burn = tcm.components["burn"]
    ratio = res.true_prop.rcs_thrust / 0.98 * 2700.0 / res.true_prop.mass0
    assert np.linalg.norm(burn) == pytest.approx(0.045 * ratio, rel=2e-3)
    post = np.linalg.norm(tcm.components["post_burn"] + tcm.components["deadband_tightening"])
    assert 2.0e-3 < post < 7.0e-3  # Roth §III-B: 4.5 +- 0.55 mm/s (one draw)
    cos = burn @ tcm.commanded_icrf / (np.linalg.norm(burn) * np.linalg.norm(tcm.commanded_icrf))
    assert cos > np.cos(np.radians(0.05))


def test_me_maneuver_dv() -> None:
    res = simulate.run(load_scenario("me_maneuver_otm480", 2.0))
    ev = res.dv[0]
    burn = ev.components["burn"]
    assert np.linalg.norm(burn) == pytest.approx(2.5, rel=3e-3)
    # the offset turn puts the TRUE thrust on the commanded direction
    cos = burn @ ev.commanded_icrf / (np.linalg.norm(burn) * 2.5)
    assert np.degrees(np.arccos(min(1.0, cos))) < 0.15
    off = np.linalg.norm(ev.components["offset_turn"] + ev.components["offset_unwind"])
    assert 5e-3 < off < 10e-3  # Goodson: ~7.6 mm/s
    assert len(res.propulsion.accel) > 0 and any(a.engine_on for a in res.propulsion.accel)
