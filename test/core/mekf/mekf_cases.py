"""Synthetic truth (frames.integrate) and stream helpers for the EKF tests."""

from __future__ import annotations

import numpy as np

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import (
    Mekf,
    MekfConfig,
    StepResult,
    calibration_matrix,
)

T0 = 1_493_000_000 * tm.NS_PER_S  # 2017-04-24, Grand Finale era


DT = 0.125


SF_BURK = (2.2e-5, -5.5e-4, 2.15e-4)  # Burk §III final calibration, fractions


FIX_SIGMA = (7.2e-5, 1.8e-5, 1.8e-5)  # config/cassini_sensors.yaml: roll, cross-boresight


class Synth:
    """Truth attitude from true rates, gyro model of Burk eq. 2, SRU fixes = truth ⊗ noise."""

    def __init__(
        self,
        duration_s: float,
        rate_fn: object,
        *,
        bias: tuple[float, float, float] = (1.5e-7, -1.0e-7, 2.0e-7),
        sf: tuple[float, float, float] = (0.0, 0.0, 0.0),
        mis: tuple[float, ...] = (0.0,) * 6,
        arw: float = 2.4e-7,
        fix_every: int = 8,
        fix_sigma: tuple[float, float, float] = FIX_SIGMA,
        suspends: tuple[tuple[float, float], ...] = (),
        status_in_suspend: bool = True,
        seed: int = 0,
    ) -> None:
        rng = np.random.default_rng(seed)
        n = round(duration_s / DT)
        t = np.arange(1, n + 1) * DT
        w_true = np.asarray(rate_fn(t - DT / 2), dtype=float).reshape(n, 3)  # type: ignore[operator]
        self.q_true = frames.integrate(frames.normalize([0.1, -0.2, 0.3, 0.9]), w_true * DT)[1:]
        c = calibration_matrix(np.asarray(sf, float), np.asarray(mis, float))
        self.bias = np.asarray(bias, float)
        phi = (w_true * DT) @ c.T + self.bias * DT + arw * np.sqrt(DT) * rng.standard_normal((n, 3))
        self.stamps = T0 + np.round(t * 1e9).astype(np.int64)
        self.iru = tm.IruSamples(self.stamps, phi / DT, phi, DT)
        self.sigma = np.asarray(fix_sigma, float)
        self.fixes: list[tm.SruFix] = []
        for k in range(fix_every - 1, n, fix_every):
            if any(a <= t[k] < e for a, e in suspends):
                if status_in_suspend:
                    self.fixes.append(
                        tm.SruFix(
                            int(self.stamps[k]),
                            tm.SidState.SUSPENDED,
                            False,
                            np.array([0.0, 0, 0, 1]),
                            np.zeros(3),
                        )
                    )
                continue
            v = self.sigma * rng.standard_normal(3)
            q = frames.normalize(frames.multiply(frames.from_rotvec(v), self.q_true[k]))
            self.fixes.append(
                tm.SruFix(int(self.stamps[k]), tm.SidState.TRACKING, True, q, self.sigma, 6)
            )

    def index(self, stamp_ns: int) -> int:
        return int(np.searchsorted(self.stamps, stamp_ns))

    def packets(self, n: int = 8) -> list[tm.IruSamples]:
        return [_cut(self.iru, a, min(a + n, len(self.iru))) for a in range(0, len(self.iru), n)]


def _cut(s: tm.IruSamples, a: int, b: int) -> tm.IruSamples:
    return tm.IruSamples(s.stamp_ns[a:b], s.rate[a:b], s.delta_angle[a:b], s.sample_interval)


def still(t: np.ndarray) -> np.ndarray:
    return np.zeros((len(t), 3))


def z_roll(rate: float, start: float, stop: float):  # type: ignore[no-untyped-def]
    def fn(t: np.ndarray) -> np.ndarray:
        w = np.zeros((len(t), 3))
        m = (t >= start) & (t < stop)
        w[m, 2] = rate
        w[m, 0] = 2e-4 * np.sin(t[m] / 300.0)
        return w

    return fn


def matched(**kw: object) -> MekfConfig:
    """Filter whose model matches the synthetic truth (no unmodelled errors)."""
    base = {
        "arw": 2.4e-7,
        "rrw": 1e-12,
        "scale_factor_sigma": 0.0,
        "misalignment_sigma": 0.0,
        "drift_sigma": 0.0,
    }
    base.update(kw)
    return MekfConfig(**base)  # type: ignore[arg-type]


def feed(f: Mekf, syn: Synth, n: int = 8) -> StepResult:
    """Online: packets of n samples, each fix right after the packet that covers it."""
    out = StepResult()
    fixes = list(syn.fixes)
    for p in syn.packets(n):
        out += f.add_iru(p)
        while fixes and fixes[0].stamp_ns <= p.stamp_ns[-1]:
            out += f.add_fix(fixes.pop(0))
    for fix in fixes:
        out += f.add_fix(fix)
    return out + f.flush()


def nees(syn: Synth, res: StepResult, skip: int = 100, every: int = 10) -> np.ndarray:
    values = []
    for e in res.estimates[skip::every]:
        d = frames.attitude_error(syn.q_true[syn.index(e.stamp_ns)], e.quaternion)
        values.append(d @ np.linalg.solve(e.covariance[:3, :3], d))
    return np.array(values)
