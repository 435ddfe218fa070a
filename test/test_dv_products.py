"""ΔV products (gnc_replay.io.dv_products)."""

from __future__ import annotations

from dv_scenarios import CFG, build_me_maneuver
from numpy.testing import assert_allclose

from gnc_replay.core import dv
from gnc_replay.io.dv_products import event_to_dict


def test_event_to_dict_is_json_ready() -> None:
    import json

    mv = build_me_maneuver()
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    for e in res.events:
        d = json.loads(json.dumps(event_to_dict(e)))
        assert d["event_id"] == e.event_id
        assert_allclose(d["dv_icrf_m_s"], e.dv_icrf)
        assert len(d["covariance_icrf_m2_s2"]) == 9
