"""The multiplicative EKF's front: inputs merged in stamp order, and its checkpoint.

See :mod:`gnc_replay.core.mekf` for the model; the state and propagation are in
:mod:`~gnc_replay.core.mekf.batch`, the fixes and suspends in
:mod:`~gnc_replay.core.mekf.suspend`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf.config import NS
from gnc_replay.core.mekf.inputs import screen_packet, slice_samples
from gnc_replay.core.mekf.results import Collector, Reset, StepResult
from gnc_replay.core.mekf.suspend import FixHandling
from gnc_replay.errors import ConfigError, SampleRejected

_EV_MODE = 0
_EV_FIX = 1


class Mekf(FixHandling):
    """The filter. Feed IRU packets and SRU fixes in any order (within the merge latency).

    Example::

        f = Mekf(MekfConfig())
        out = f.add_iru(samples) + f.add_fix(fix) + f.flush()

    Args:
        config: filter settings (defaults when None).

    Raises:
        ConfigError: when the settings are out of range.
    """

    def reset(self, stamp_ns: int, reason: str) -> StepResult:
        """Clear the whole state (attitude, bias, buffers); the next fix initializes.

        Calibration mode and counters survive.
        """
        out = Collector()
        self._reset(out, stamp_ns, reason)
        return out.freeze()

    def _reset(self, out: Collector, stamp_ns: int, reason: str) -> None:
        cal = self._calibration
        self._clear()
        self._calibration = cal
        self.P = np.zeros((self.n_states, self.n_states))
        self.reset_count += 1
        out.resets.append(Reset(int(stamp_ns), reason))

    # ------------------------------------------------------------------ inputs
    def add_iru(self, samples: tm.IruSamples) -> StepResult:
        """Buffer one packet of IRU samples and process what the watermark allows."""
        out = Collector()
        self._add_iru(out, samples)
        self._advance(out, final=False)
        return out.freeze()

    def _add_iru(self, out: Collector, s: tm.IruSamples) -> None:
        t = np.asarray(s.stamp_ns, dtype=np.int64)
        if t.shape[0] == 0:
            return
        rate = np.asarray(s.rate, dtype=np.float64).reshape(-1, 3)
        phi = np.asarray(s.delta_angle, dtype=np.float64).reshape(-1, 3)
        if rate.shape[0] != t.shape[0] or phi.shape[0] != t.shape[0]:
            self._count(out, "iru_malformed", int(t[-1]), "rate/delta-angle lengths", len(t))
            return
        if math.isfinite(s.sample_interval) and s.sample_interval > 0.0:
            self._interval = float(s.sample_interval)
        jump = self.config.time_jump_s * NS
        if self._last_iru is not None and int(t[0]) < self._last_iru - jump:
            self._reset(
                out,
                int(t[0]),
                f"IRU time jumped backwards by {(self._last_iru - int(t[0])) / NS:.3f} s",
            )
        floor = self._last_iru if self._last_iru is not None else np.iinfo(np.int64).min
        t, rate, phi, dropped = screen_packet(
            t, rate, phi, floor, self.config.max_rate, self._interval
        )
        for bad in dropped:
            self._note(out, bad)
        if not len(t):
            return
        self._last_iru = int(t[-1])
        self._chunks.append((t, phi, rate))

    def add_fix(self, fix: tm.SruFix) -> StepResult:
        """Buffer one SRU output (fix or suspend status) and process what is ready."""
        out = Collector()
        self._add_fix(out, fix)
        self._advance(out, final=False)
        return out.freeze()

    def _add_fix(self, out: Collector, fix: tm.SruFix) -> None:
        stamp = int(fix.stamp_ns)
        cfg = self.config
        if self._last_sru is not None and stamp < self._last_sru - cfg.time_jump_s * NS:
            self._reset(
                out, stamp, f"SRU time jumped backwards by {(self._last_sru - stamp) / NS:.3f} s"
            )
        if self._last_sru is not None and stamp <= self._last_sru:
            self._count(out, "fix_out_of_order", stamp, "SRU stamp not after the previous one")
            return
        if self._t_proc is not None and stamp < self._t_proc:
            self._count(
                out,
                "fix_late",
                stamp,
                f"fix {(self._t_proc - stamp) / NS:.3f} s behind the processed IRU time",
            )
            return
        if self._last_iru is not None and stamp > self._last_iru + cfg.max_fix_lead_s * NS:
            self._count(
                out,
                "fix_future",
                stamp,
                f"fix {(stamp - self._last_iru) / NS:.3f} s ahead of the newest IRU sample",
            )
            return
        if fix.valid:  # a status message's attitude and sigma are never used
            q = np.asarray(fix.quaternion, dtype=np.float64)
            sigma = np.asarray(fix.sigma, dtype=np.float64)
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    q = tm.check_unit_quaternion(q, f"fix at {stamp}")
            except SampleRejected as exc:
                self._count(out, "fix_quaternion", stamp, str(exc))
                return
            if sigma.shape != (3,) or not (np.isfinite(sigma).all() and (sigma > 0).all()):
                self._count(out, "fix_sigma", stamp, f"fix sigma {sigma.tolist()} rejected")
                return
        self._last_sru = stamp
        if fix.valid:
            fix = replace(fix, quaternion=q, sigma=sigma)
        self._push_event(stamp, _EV_FIX, fix)

    def set_calibration(self, on: bool, stamp_ns: int | None = None) -> StepResult:
        """Switch calibration (15-state) mode at ``stamp_ns`` (now when None)."""
        out = Collector()
        if stamp_ns is None or (self._t_proc is not None and stamp_ns <= self._t_proc):
            self.calibration = on
        else:
            self._push_event(int(stamp_ns), _EV_MODE, bool(on))
            self._advance(out, final=False)
        return out.freeze()

    def _push_event(self, stamp: int, kind: int, payload: Any) -> None:
        self._ev_order += 1
        bisect.insort(self._events, (stamp, kind, self._ev_order, payload))

    def flush(self) -> StepResult:
        """Process everything buffered (end of data)."""
        out = Collector()
        self._advance(out, final=True)
        return out.freeze()

    def run(self, iru: tm.IruSamples, fixes: list[tm.SruFix]) -> StepResult:
        """Offline: feed a whole IRU history and its fixes in stamp order, then flush."""
        out = Collector()
        stamps = np.asarray(iru.stamp_ns, dtype=np.int64)
        start = 0
        for fix in sorted(fixes, key=lambda f: f.stamp_ns):
            stop = int(np.searchsorted(stamps, fix.stamp_ns, side="right")) + 1
            if stop > start:
                self._add_iru(out, slice_samples(iru, start, stop))
                start = stop
            self._add_fix(out, fix)
            self._advance(out, final=False)
        if start < len(stamps):
            self._add_iru(out, slice_samples(iru, start, len(stamps)))
        self._advance(out, final=True)
        return out.freeze()

    # ------------------------------------------------------------------ merge
    def _advance(self, out: Collector, final: bool) -> None:
        cfg = self.config
        while self._events:
            stamp = self._events[0][0]
            if not final and (self._last_iru is None or self._last_iru < stamp):
                break  # wait for the IRU sample at or after the event
            payload = self._events[0][3]
            if (
                self._events[0][1] == _EV_FIX
                and not payload.valid
                and (self._in_suspend or payload.state != tm.SidState.SUSPENDED)
            ):
                self._events.pop(0)  # a status that changes nothing: no need to split here
                continue
            self._process_until(out, stamp, hold=True)
            use = self._confirmation(out, final) if self._events[0][1] == _EV_FIX else True
            if use is None:
                break  # a reacquisition waits for the fixes that confirm it
            _, kind, _, payload = self._events.pop(0)
            if kind == _EV_MODE:
                self.calibration = bool(payload)
            elif use:
                self._apply_fix(out, payload)
            if self._held and not (self._events and self._events[0][0] == stamp):
                # the estimate at the event's own sample includes the event
                self._held = False
                if self.initialized:
                    out.estimates.append(self._estimate())
        if final:
            limit = np.iinfo(np.int64).max
        else:
            if self._last_iru is None:
                return
            limit = self._last_iru - int(cfg.merge_latency_s * NS)
            if self._last_sru is not None:
                limit = max(limit, self._last_sru)
            if self._events:
                limit = min(limit, self._events[0][0])
            done = self._t_proc if self._t_proc is not None else limit
            if limit - done < cfg.batch_s * NS:
                return  # too little pending for a batch: wait for more
        self._process_until(out, limit)

    # ------------------------------------------------------------------ checkpoint
    _STATE_SCALARS = (
        "initialized",
        "_cal_applied",
        "_since",
        "_t_proc",
        "_last_iru",
        "_last_sru",
        "_last_fix",
        "_last_valid_seen",
        "_interval",
        "_ev_order",
        "_in_suspend",
        "_suspend_start",
        "_lost",
        "_consecutive_rejections",
        "_held",
        "_calibration",
        "_suspend_count",
        "reset_count",
    )
    _STATE_ARRAYS = (
        "q",
        "bias",
        "scale_factor",
        "misalignment",
        "_cinv",
        "_swept",
        "P",
        "_p_bias",
        "_accum",
        "_prev_rate",
        "_rate",
        "_pend_t",
        "_pend_phi",
        "_pend_rate",
    )

    @property
    def newest_iru_ns(self) -> int | None:
        """Stamp of the newest accepted IRU sample (buffered or processed), UTC POSIX ns."""
        return self._last_iru

    def export_state(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The whole filter state (not the config), for a checkpoint.

        Returns:
            JSON-able scalars (stamps UTC POSIX ns, None where unset, counters) and numeric
            arrays (attitude, bias rad/s, covariance, merge buffer, queued fixes/modes).
        """
        self._gather()
        meta: dict[str, Any] = {k: _plain(getattr(self, k)) for k in self._STATE_SCALARS}
        meta["counters"] = dict(self.counters)
        arrays: dict[str, NDArray[Any]] = {
            k: np.asarray(getattr(self, k)) for k in self._STATE_ARRAYS
        }
        ev_i = np.zeros((len(self._events), 8), dtype=np.int64)
        ev_f = np.zeros((len(self._events), 7))
        for n, (stamp, kind, order, payload) in enumerate(self._events):
            if kind == _EV_FIX:
                fix = (payload.valid, payload.state, payload.stars, payload.unit_id, payload.seq)
                ev_i[n] = (stamp, kind, order, *fix)
                ev_f[n, :4] = payload.quaternion
                ev_f[n, 4:] = payload.sigma
            else:
                ev_i[n, :4] = (stamp, kind, order, bool(payload))
        arrays["events_int"] = ev_i
        arrays["events_float"] = ev_f
        return meta, arrays

    def import_state(self, meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> None:
        """Restore a state from :meth:`export_state` (same config assumed).

        Raises:
            ConfigError: when the state does not fit this filter (missing keys, shapes).
        """
        try:
            for k in self._STATE_SCALARS:
                setattr(self, k, meta[k])
            self.counters = {str(k): int(v) for k, v in meta["counters"].items()}
            for k in self._STATE_ARRAYS:
                ref = getattr(self, k)
                value = np.array(arrays[k], dtype=ref.dtype)
                if k != "P" and ref.ndim != value.ndim:
                    raise ConfigError(f"filter state {k}: shape {value.shape}")
                setattr(self, k, value)
            self._chunks = []
            if self.P.shape != (self.n_states, self.n_states):
                raise ConfigError(f"filter state P: shape {self.P.shape}, {self.n_states} states")
            events: list[tuple[int, int, int, Any]] = []
            for row, f in zip(arrays["events_int"].tolist(), arrays["events_float"], strict=True):
                stamp, kind, order = int(row[0]), int(row[1]), int(row[2])
                if kind == _EV_FIX:
                    payload: Any = tm.SruFix(
                        stamp,
                        tm.SidState(int(row[4])),
                        bool(row[3]),
                        np.array(f[:4]),
                        np.array(f[4:]),
                        int(row[5]),
                        int(row[6]),
                        int(row[7]),
                    )
                else:
                    payload = bool(row[3])
                events.append((stamp, kind, order, payload))
            self._events = events
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"filter state does not fit this filter: {exc!r}") from exc


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python one (JSON-able); anything else unchanged."""
    return v.item() if isinstance(v, np.generic) else v
