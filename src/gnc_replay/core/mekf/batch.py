"""The EKF's state and its propagation through batches of IRU samples (Burk eq. 1–2).

:class:`BatchPropagator` holds the whole filter state and propagates it through the samples
that the merge releases: gaps are bridged (:func:`~gnc_replay.core.mekf.inputs.bridge_gaps`),
the batch is cut at the output grid and at lost-attitude gaps, and each run of segments is
propagated in one vectorized pass (:mod:`gnc_replay.core.mekf.propagation`). Fix handling
(:mod:`gnc_replay.core.mekf.suspend`) and the input merge (:class:`~gnc_replay.core.mekf.Mekf`)
are built on it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from gnc_replay.core import frames
from gnc_replay.core.mekf.config import MIS_INDEX, NS, FilterMode, MekfConfig
from gnc_replay.core.mekf.inputs import bridge_gaps
from gnc_replay.core.mekf.propagation import (
    I3,
    chain,
    segment_covariances,
    segment_noise,
    sum_outer,
    to_matrix_short,
)
from gnc_replay.core.mekf.results import BadInput, Collector, Estimate

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


class BatchPropagator:
    """Filter state (attitude, bias, calibration, covariance, merge buffer) and propagation.

    The base of :class:`~gnc_replay.core.mekf.Mekf`; see there for use.

    Args:
        config: filter settings (defaults when None).

    Raises:
        ConfigError: when the settings are out of range.
    """

    def __init__(self, config: MekfConfig | None = None) -> None:
        self.config = config or MekfConfig()
        self.config.validate()
        self._gate2 = float(chi2.ppf(self.config.gate_probability, 3))
        self.counters: dict[str, int] = {}
        self._suspend_count = 0
        self.reset_count = 0
        self._clear()
        self.calibration = bool(self.config.calibration)

    # ------------------------------------------------------------------ state
    def _clear(self) -> None:
        cfg = self.config
        self.initialized = False
        self.q = frames.identity()
        self.bias = np.array(cfg.initial_bias, dtype=np.float64)
        self.scale_factor = np.zeros(3)
        self.misalignment = np.zeros(6)
        self._cinv = np.eye(3)
        self._cal_applied = False
        self.P = np.zeros((6, 6))
        self._p_bias = np.eye(3) * cfg.initial_bias_sigma**2
        self._accum = np.zeros(3)  # |φ| per axis since the last fix (6-state SF noise)
        self._swept = np.zeros(3)  # |φ| per axis since the last fix, either mode (gate)
        self._since = 0.0  # s of propagation since the last fix (drift noise)
        self._t_proc: int | None = None  # last processed IRU stamp
        self._last_iru: int | None = None  # newest accepted IRU stamp
        self._last_sru: int | None = None  # newest SRU message stamp
        self._last_fix: int | None = None  # last accepted (or init) fix
        self._last_valid_seen: int | None = None
        self._prev_rate = np.zeros(3)
        self._rate = np.zeros(3)
        self._interval = 0.125
        self._pend_t: IntArray = np.zeros(0, dtype=np.int64)
        self._pend_phi: Array = np.zeros((0, 3))
        self._pend_rate: Array = np.zeros((0, 3))
        self._chunks: list[tuple[IntArray, Array, Array]] = []  # not yet in _pend_*
        self._events: list[tuple[int, int, int, Any]] = []
        self._ev_order = 0
        self._in_suspend = False
        self._suspend_start: int | None = None
        self._lost = False
        self._consecutive_rejections = 0
        self._held = False

    @property
    def calibration(self) -> bool:
        """Calibration (15-state) mode."""
        return self._calibration

    @calibration.setter
    def calibration(self, on: bool) -> None:
        self._calibration = bool(on)
        if self.initialized:
            self._resize()
        else:
            self.P = np.zeros((self.n_states, self.n_states))

    @property
    def n_states(self) -> int:
        """6, or 15 in calibration mode."""
        return 15 if self._calibration else 6

    def _resize(self) -> None:
        n = self.n_states
        if self.P.shape[0] == n:
            return
        cfg = self.config
        new = np.zeros((n, n))
        k = min(n, self.P.shape[0])
        new[:k, :k] = self.P[:k, :k]
        if n == 15:
            new[6:9, 6:9] = np.eye(3) * cfg.initial_scale_factor_sigma**2
            new[9:, 9:] = np.eye(6) * cfg.initial_misalignment_sigma**2
        self.P = new

    @property
    def mode(self) -> FilterMode:
        """Star-aided while fixes arrive, gyro-only through suspends and timeouts."""
        if self._in_suspend or self._last_fix is None or self._t_proc is None:
            return FilterMode.GYRO_ONLY
        if (self._t_proc - self._last_fix) / NS > self.config.fix_timeout_s:
            return FilterMode.GYRO_ONLY
        return FilterMode.STAR_AIDED

    @property
    def time_ns(self) -> int | None:
        """Stamp of the last processed IRU sample."""
        return self._t_proc

    @property
    def last_fix_ns(self) -> int | None:
        """Stamp of the last accepted fix."""
        return self._last_fix

    @property
    def open_suspend_start_ns(self) -> int | None:
        """Start of the SID suspend the filter is in, UTC POSIX ns (None outside one)."""
        return self._suspend_start if self._in_suspend else None

    @property
    def pending(self) -> int:
        """IRU samples and fix/mode events waiting in the merge buffer."""
        self._gather()
        return int(self._pend_t.shape[0]) + len(self._events)

    def _gather(self) -> None:
        """Append the packets buffered since the last call to the merge buffer arrays."""
        if not self._chunks:
            return
        ts, phis, rates = zip(*self._chunks, strict=True)
        self._chunks = []
        self._pend_t = np.concatenate((self._pend_t, *ts))
        self._pend_phi = np.concatenate((self._pend_phi, *phis))
        self._pend_rate = np.concatenate((self._pend_rate, *rates))

    def _count(self, out: Collector, kind: str, stamp: int, detail: str, n: int = 1) -> None:
        self._note(out, BadInput(int(stamp), kind, detail, n))

    def _note(self, out: Collector, bad: BadInput) -> None:
        self.counters[bad.kind] = self.counters.get(bad.kind, 0) + bad.count
        out.bad_inputs.append(bad)

    def _estimate(self) -> Estimate:
        assert self._t_proc is not None
        since = math.inf if self._last_fix is None else (self._t_proc - self._last_fix) / NS
        return Estimate(
            stamp_ns=self._t_proc,
            quaternion=self.q.copy(),
            rate=self._rate.copy(),
            bias=self.bias.copy(),
            scale_factor=self.scale_factor.copy(),
            misalignment=self.misalignment.copy(),
            n_states=self.n_states,
            covariance=self.P.copy(),
            mode=self.mode,
            time_since_fix=since,
        )

    def estimate(self) -> Estimate | None:
        """Current estimate at the last processed sample (None before the first fix)."""
        if not self.initialized or self._t_proc is None:
            return None
        return self._estimate()

    # ------------------------------------------------------------------ propagation
    def _process_until(self, out: Collector, limit: int, hold: bool = False) -> None:
        """Propagate through every pending sample stamped ≤ ``limit``.

        With ``hold``, an estimate due at a sample stamped exactly ``limit`` is held back
        (``self._held``) for the caller to emit after the event at that stamp.
        """
        self._gather()
        n = int(np.searchsorted(self._pend_t, limit, side="right"))
        if n == 0:
            return
        t, phi, rate = self._pend_t[:n], self._pend_phi[:n], self._pend_rate[:n]
        self._pend_t, self._pend_phi, self._pend_rate = (
            self._pend_t[n:],
            self._pend_phi[n:],
            self._pend_rate[n:],
        )
        prev = self._t_proc if self._t_proc is not None else int(t[0]) - int(self._interval * NS)
        dt_ns = np.diff(np.concatenate(([prev], t)))
        gaps = bridge_gaps(
            t, rate, dt_ns, self._prev_rate, self._interval, self.config, self._in_suspend
        )
        for note in gaps.notes:
            if note.bridged:
                self.counters["iru_gap_samples"] = (
                    self.counters.get("iru_gap_samples", 0) + note.samples
                )
            if note.detail is not None:
                self._count(out, "iru_gap", note.stamp_ns, note.detail, note.samples)
        lost_at, bridge_var = gaps.lost_at, gaps.variance
        emit, segments = _output_segments(t, prev, lost_at, self.config.output_interval_s)
        phi_all = phi if gaps.extra is None else phi + gaps.extra
        dt_all = dt_ns / NS
        g = 0
        while g < len(segments):
            if segments[g][0] in lost_at:
                self._lost = True
                self.initialized = False
            j = g + 1  # a group: segments up to the next cut, propagated in one pass
            while j < len(segments) and segments[j][0] not in lost_at:
                j += 1
            group = segments[g:j]
            g = j
            if self.initialized and self.n_states == 6 and len(group) > 1:
                done: Iterator[int] = self._propagate_segments(
                    t, phi_all, rate, dt_all, bridge_var, group
                )
            else:
                done = self._propagate_each(t, phi_all, rate, dt_all, bridge_var, group)
            for b in done:
                if emit[b - 1] and self.initialized:
                    if hold and b == n and int(t[b - 1]) == limit:
                        self._held = True
                    else:
                        out.estimates.append(self._estimate())

    def _propagate_each(
        self,
        t: IntArray,
        phi: Array,
        rate: Array,
        dt: Array,
        bvar: Array | None,
        group: list[tuple[int, int]],
    ) -> Iterator[int]:
        """Propagate segment by segment; yield each segment's end index."""
        for a, b in group:
            self._propagate(
                t[a:b], phi[a:b], rate[a:b], dt[a:b], None if bvar is None else bvar[a:b]
            )
            yield b

    def _propagate_segments(
        self,
        t: IntArray,
        phi_m: Array,
        rate: Array,
        dt: Array,
        bvar: Array | None,
        group: list[tuple[int, int]],
    ) -> Iterator[int]:
        """:meth:`_propagate` over consecutive segments in one vectorized pass (6 states).

        The attitude chain and every per-sample term are computed once for the whole
        group; per segment only the sums are taken (``np.add.reduceat``) and the
        covariance stepped, so the state after each segment (yielded as its end index) is
        what :meth:`_propagate` would leave, to rounding.
        """
        lo, hi = group[0][0], group[-1][1]
        starts = np.array([a - lo for a, _ in group])
        stops = np.array([b - lo for _, b in group])
        t, phi_m, rate, dt = t[lo:hi], phi_m[lo:hi], rate[lo:hi], dt[lo:hi]
        bias = self.bias
        raw = phi_m - np.outer(dt, bias)
        phi = raw @ self._cinv.T if self._cal_applied else raw
        qs = chain(self.q, phi)
        swept = self._swept + np.cumsum(np.abs(phi), axis=0)
        rot = to_matrix_short(qs)  # (K+1, 3, 3); rot[k + 1] after sample k
        after_t = rot[1:].transpose(0, 2, 1)  # R_{k+1}^T
        bias_sums = np.add.reduceat(after_t * dt[:, None, None], starts, axis=0)
        totals = np.add.reduceat(dt, starts)
        q_yy, acc, tk = segment_noise(
            self.config,
            self._accum,
            self._since,
            phi,
            dt,
            totals,
            rot,
            starts,
            bvar[lo:hi] if bvar is not None else None,
        )
        p_all = segment_covariances(self.P, rot, stops, bias_sums, totals, q_yy, self.config.rrw)
        lasts = stops - 1
        prev_rates = rate[lasts]  # a copy (fancy index): the rate of each segment's end
        if self._cal_applied:
            rates = [(self._cinv @ (r - bias)).astype(np.float64) for r in prev_rates]
        else:
            rates = list(prev_rates - bias)
        stamps = t[lasts].tolist()
        since = tk[lasts].tolist() if tk is not None else None
        for j, (_, b) in enumerate(group):
            end = int(stops[j])
            if acc is not None:
                self._accum = acc[end - 1]
            if since is not None:
                self._since = since[j]
            self._swept = swept[end - 1]
            self.P = p_all[j]
            self.q = qs[end]
            self._t_proc = stamps[j]
            self._prev_rate = prev_rates[j]
            self._rate = rates[j]
            yield b

    def _propagate(
        self, t: IntArray, phi_m: Array, rate: Array, dt: Array, bvar: Array | None
    ) -> None:
        """Propagate attitude and covariance through one run of samples."""
        self._t_proc = int(t[-1])
        self._prev_rate = rate[-1].copy()
        if not self.initialized:
            return
        cfg = self.config
        bias = self.bias
        raw = phi_m - np.outer(dt, bias)
        phi = raw @ self._cinv.T if self._cal_applied else raw
        self._rate = (
            self._cinv @ (rate[-1] - bias) if self._cal_applied else rate[-1] - bias
        ).astype(np.float64)
        qs = chain(self.q, phi)
        self.q = qs[-1]
        self._swept = self._swept + np.abs(phi).sum(axis=0)
        rot = to_matrix_short(qs)  # (K+1, 3, 3)
        m = rot[-1] @ rot[1:].transpose(0, 2, 1)  # M_k = R_K R_{k+1}^T
        k = len(t)
        ns = self.n_states
        total = float(dt.sum())
        md = m * dt[:, None, None]
        phi_full = np.eye(ns)
        phi_full[0:3, 0:3] = rot[-1] @ rot[0].T
        phi_full[0:3, 3:6] = md.sum(axis=0)  # Σ M_k Δt_k: bias → attitude
        q_mat = np.zeros((ns, ns))
        v2, u2 = cfg.arw**2, cfg.rrw**2
        # angle and rate random walk: the classical discrete form (Farrenkopf); the rate
        # random walk part is ~1e-20 rad² per packet, so the rotation within it is ignored
        qtt = I3 * (v2 * total + u2 * total**3 / 3.0)
        if u2 > 0.0:
            q_mat[0:3, 3:6] = I3 * (u2 * total**2 / 2.0)
            q_mat[3:6, 0:3] = q_mat[0:3, 3:6]
            q_mat[3:6, 3:6] = I3 * (u2 * total)
        if ns == 15:
            w = phi / dt[:, None]  # corrected rate ≈ true rate
            g = np.zeros((k, 3, 9))
            g[:, 0, 0], g[:, 1, 1], g[:, 2, 2] = w[:, 0], w[:, 1], w[:, 2]
            for col, (i, j) in enumerate(MIS_INDEX):
                g[:, i, 3 + col] = w[:, j]
            mg = md @ g  # M_k G_k dt_k
            phi_full[0:3, 6:15] = mg.sum(axis=0)
            c2 = cfg.calibration_process_noise**2
            if c2 > 0.0:
                tsum = np.cumsum(mg[::-1], axis=0)[::-1]
                t_after = np.concatenate((tsum[1:], np.zeros((1, 3, 9))), axis=0)
                qtt += c2 * sum_outer(t_after * np.sqrt(dt)[:, None, None])
                q_mat[0:3, 6:15] = c2 * np.tensordot(dt, t_after, axes=1)
                q_mat[6:15, 0:3] = q_mat[0:3, 6:15].T
                q_mat[6:15, 6:15] = np.eye(9) * (c2 * total)
        else:
            # unmodelled scale factor / misalignment: variance grows with the rotation
            sf2, mis2 = cfg.scale_factor_sigma**2, cfg.misalignment_sigma**2
            if sf2 > 0.0 or mis2 > 0.0:
                acc = self._accum + np.cumsum(np.abs(phi), axis=0)
                acc_prev = np.concatenate((self._accum[None, :], acc[:-1]), axis=0)
                a2, p2 = acc**2, acc_prev**2
                var = sf2 * (a2 - p2) + mis2 * ((a2 - p2).sum(axis=1, keepdims=True) - (a2 - p2))
                qtt += sum_outer(m * np.sqrt(var)[:, None, :])
                self._accum = acc[-1]
        d2 = cfg.drift_sigma**2
        if d2 > 0.0:
            tk = self._since + np.cumsum(dt)
            inc = d2 * (tk**2 - np.concatenate(([self._since], tk[:-1])) ** 2)
            qtt += I3 * float(inc.sum())
            self._since = float(tk[-1])
        if bvar is not None and bvar.any():
            qtt += sum_outer(m * np.sqrt(bvar)[:, None, None])
        q_mat[0:3, 0:3] = qtt
        # filterpy.kalman.predict without its state and control terms: the same
        # products in the same order, ΦPΦᵀ + Q
        p = np.dot(np.dot(phi_full, self.P), phi_full.T) + q_mat
        self.P = 0.5 * (p + p.T)


def _output_segments(
    t: IntArray, prev: int, lost_at: list[int], output_interval_s: float
) -> tuple[NDArray[np.bool_], list[tuple[int, int]]]:
    """Where a batch emits estimates, and its segments (index ranges) between them.

    Args:
        t: (N,) stamps of the batch, UTC POSIX ns.
        prev: stamp of the sample before the batch, ns.
        lost_at: samples that start a segment anew (after a gap too long to bridge).
        output_interval_s: data-time grid of the estimates, s; ≤ 0: every sample.

    Returns:
        (N,) True where an estimate is due after the sample, and the (start, stop)
        ranges of the segments, in order, covering the batch.
    """
    n = t.shape[0]
    out_ns = round(output_interval_s * NS)
    emit = np.zeros(n, dtype=bool)
    if out_ns <= 0:
        emit[:] = True
    else:
        grid = t // out_ns
        prev_grid = np.concatenate(([prev // out_ns], grid[:-1]))
        emit = grid != prev_grid
    # segment bounds: after each emitting sample, at each lost-attitude start, 0 and n
    bounds = sorted({0, n, *(np.flatnonzero(emit) + 1).tolist(), *lost_at})
    return emit, list(itertools.pairwise(bounds))
