"""Streaming back-correction of every suspend: the reacquisition node's whole logic."""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.core.iru.evidence import Evidence
from gnc_replay.core.reacq.buffers import Series
from gnc_replay.core.reacq.config import NS_PER_S, ReacqConfig
from gnc_replay.core.reacq.correction import correct
from gnc_replay.core.reacq.gaps import Flag, describe, holes, split_at
from gnc_replay.core.reacq.gyro import gyro_rotation, propagation_bias
from gnc_replay.core.reacq.history import ReacqMeasurement, SuspendHistory
from gnc_replay.core.reacq.joint import fit_joint
from gnc_replay.core.reacq.measurement import estimate_reacquisition
from gnc_replay.core.reacq.priors import GyroPrior, Priors, StartPrior, same_prior
from gnc_replay.core.reacq.products import (
    SuspendProduct,
    information,
    information_id,
    make_product,
    refit,
)
from gnc_replay.core.reacq.report import summarize
from gnc_replay.core.reacq.state import Pending, PipelineState
from gnc_replay.errors import InputError, SampleRejected

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Data time between two prunes of the held data, ns (a prune is a walk of the front).
_PRUNE_EVERY_NS = 10 * NS_PER_S
#: A sample older than its stream's newest by more than this breaks the stream (as the
#: EKF's ``time_jump_s``), ns: it is left out, and what the stream holds after the break
#: is not contiguous with what it held before.
_BREAK_NS = NS_PER_S
#: The gyro prior of one suspend: (its information id, "" for none; its reacquisition time,
#: UTC POSIX ns) -> the prior (None: the configured one).
GyroPriorSource = Callable[[str, int], GyroPrior | None]
#: A gyro-only run that ended less than this long ago (data time, ns) is kept: its
#: reacquisition event may still come.
_RETAIN_NS = int(3600 * NS_PER_S)


def _span(t: IntArray) -> tuple[int, int, bool]:
    """The first and last of the stamps ``t`` (one or more) and whether they rise strictly
    (a packet's few compared in Python: faster than numpy's temporaries)."""
    if t.shape[0] > 64:
        return int(t[0]), int(t[-1]), bool((t[1:] > t[:-1]).all())
    v = t.tolist()
    return v[0], v[-1], all(map(operator.lt, v, v[1:]))


@dataclass(frozen=True)
class Unwritten:
    """A suspend that ended without products, and why (stamps UTC POSIX ns)."""

    suspend_id: str
    start_ns: int
    end_ns: int
    reason: str


class ReacqPipeline(PipelineState):
    """Streaming back-correction of every suspend: the reacquisition node's whole logic.

    Feed it the gyro-only history being corrected (:meth:`add_history`), IRU delta angles
    (:meth:`add_iru`), SRU fixes (:meth:`add_fix`) and reacquisition events
    (:meth:`add_event`); :meth:`advance` finishes the suspends whose post-reacquisition
    window of fixes has passed, :meth:`flush` finishes everything (a suspend still in
    progress is corrected from the prior and marked as not ended). Message-free.

    A fallback history (:meth:`add_fallback`, the EKF's when the onboard one is corrected)
    is corrected instead for a suspend the history holds no gyro-only sample of; a suspend
    neither covers is listed in :attr:`unwritten`.

    A history given with its filter covariance (the EKF's) is corrected with the start
    attitude and bias-error priors of that covariance at the suspend's first sample instead
    of the configured, onboard-tuned ones (:class:`~.priors.StartPrior`). With
    :attr:`gyro_prior` set (a mission-level IRU calibration) suspends are fitted against it
    (all 9 gyro parameters), with :attr:`gyro_priors` against the prior it serves each
    suspend (e.g. leave-one-out, at its reacquisition time); :meth:`refit` gives a finished
    suspend's next version against a new one, :meth:`refit_changed` that of every finished
    suspend whose served prior changed, :meth:`information` what a suspend says about the
    gyro parameters.

    Args:
        config: priors and settings. :meth:`joint_products` fits the finished suspends
            jointly on request.
        labels: how the history and the fallback history are named in the reasons of
            :attr:`unwritten` ("" for the fallback: there is none).
    """

    def __init__(
        self, config: ReacqConfig, labels: tuple[str, str] = ("history", "fallback history")
    ) -> None:
        self.config = config
        self.labels = labels
        #: the history being corrected: q J2000 → body, gyro-only flag
        self._hist = Series((4, np.float64), (0, np.bool_))
        # The last gyro-only run of the history, kept as it grows so that _prune needs no
        # walk over it: stamps of its first and last samples (None: no gyro-only sample yet).
        self._run_first_ns: int | None = None
        self._run_last_ns: int | None = None
        #: IRU delta angles, rad body
        self._deltas = Series((3, np.float64))
        #: valid SRU fixes: q J2000 → body, 1σ rad body
        self._fixes = Series((4, np.float64), (3, np.float64))
        self._pending: list[Pending] = []
        self._last_end_ns = -(2**62)
        self._unended_count = 0
        self.finished: list[SuspendProduct] = []
        self.latest_ns = -(2**62)
        self._pruned_ns = -(2**62)  # latest_ns at the last prune
        #: newest stamp seen per input stream: history, IRU, SRU
        self._stream_ns = [-(2**62)] * 3
        #: IRU samples left out as damaged (NaN, inf, more than 1 rad in one sample).
        self.dropped_iru = 0
        #: samples per stream (history, IRU, SRU) that arrived more than ``_BREAK_NS`` older
        #: than their stream's newest: left out (they never reshape what is held)
        self.late = [0, 0, 0]
        #: the stamps of those late samples: a reacquisition window is measured only up to
        #: the first break inside it (the data held after it have a hole)
        self._breaks: list[int] = []
        #: reacquisition events for a suspend already finished (its products are frozen)
        self.stale_events = 0
        #: the fallback history (q J2000 → body, gyro-only flag) and its last gyro-only
        #: run's first and last stamps
        self._alt = Series((4, np.float64), (0, np.bool_))
        self._alt_run: list[int | None] = [None, None]
        #: suspends ended without products (the node reports and clears them)
        self.unwritten: list[Unwritten] = []
        #: filter covariances (6 × 6 [δθ, δb], flattened) of the history and the fallback
        #: history, when they come with one (the EKF's)
        self._hist_cov = Series((36, np.float64))
        self._alt_cov = Series((36, np.float64))
        #: the gyro prior suspends finished from now on are fitted against (None: config's)
        self.gyro_prior: GyroPrior | None = None
        #: the gyro prior of each suspend finished from now on, by its information id and
        #: reacquisition time (None: :attr:`gyro_prior`); e.g. an IRU knowledge's prior_for
        self.gyro_priors: GyroPriorSource | None = None

    # ------------------------------------------------------------------ inputs
    def add_history(
        self,
        stamp_ns: int,
        attitude: ArrayLike,
        gyro_only: bool,
        covariance: ArrayLike | None = None,
    ) -> None:
        """One sample of the history being corrected (onboard or EKF), in stamp order
        (``covariance``: the EKF's 6 × 6 [δθ rad, δb rad/s] body block, when it has one)."""
        stamp_ns = int(stamp_ns)
        last = self._hist.last_ns
        if last is not None and stamp_ns <= last:
            self._late(0, stamp_ns)
            return
        if covariance is not None:
            self._hist_cov.append(stamp_ns, np.asarray(covariance, dtype=np.float64).ravel())
        gyro = bool(gyro_only)
        if gyro:
            if not (last is not None and self._hist.last(1)):
                self._run_first_ns = stamp_ns  # a new gyro-only run starts here
            self._run_last_ns = stamp_ns
        self._hist.append(stamp_ns, frames.normalize(attitude), gyro)
        self.latest_ns = max(self.latest_ns, stamp_ns)
        self._stream_ns[0] = max(self._stream_ns[0], stamp_ns)

    def add_fallback(
        self,
        stamp_ns: int,
        attitude: ArrayLike,
        gyro_only: bool,
        covariance: ArrayLike | None = None,
    ) -> None:
        """One sample of the fallback history, in stamp order (one not after the last held
        is dropped: the stream comes in order from one node, so that is a repeat);
        ``covariance`` as :meth:`add_history`'s."""
        stamp_ns = int(stamp_ns)
        last = self._alt.last_ns
        if last is not None and stamp_ns <= last:
            return
        if covariance is not None:
            self._alt_cov.append(stamp_ns, np.asarray(covariance, dtype=np.float64).ravel())
        gyro = bool(gyro_only)
        if gyro:
            if not (last is not None and self._alt.last(1)):
                self._alt_run[0] = stamp_ns
            self._alt_run[1] = stamp_ns
        self._alt.append(stamp_ns, frames.normalize(attitude), gyro)

    def add_iru(self, stamp_ns: ArrayLike, delta_angle: ArrayLike) -> None:
        """IRU samples (end of interval stamps, body delta angles), in stamp order."""
        t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        d = np.asarray(delta_angle, dtype=np.float64).reshape(-1, 3)
        if d.shape[0] != t.shape[0]:
            raise SampleRejected(f"{t.shape[0]} IRU stamps but {d.shape[0]} delta angles")
        if not t.size:
            return
        last = self._deltas.last_ns
        first, newest, rising = _span(t)
        after = last is None or first > last
        if after and rising and bool(np.abs(d).max() <= 1.0):
            self._deltas.extend(t, d)  # the usual packet: in order and sound
            self.latest_ns = max(self.latest_ns, newest)
            self._stream_ns[1] = max(self._stream_ns[1], newest)
            return
        sound: NDArray[np.bool_] = np.asarray((np.abs(d) <= 1.0).all(axis=1))  # NaN/inf/huge
        if rising and after:
            self.dropped_iru += int(t.size - sound.sum())  # in order: only damage drops
            self._deltas.extend(t[sound], d[sound])
        else:
            for ti, di, ok in zip(t.tolist(), d, sound, strict=True):
                last = self._deltas.last_ns
                if last is not None and ti <= last:
                    self._late(1, ti)
                    continue
                if not ok:
                    self.dropped_iru += 1
                    continue
                self._deltas.append(int(ti), di)
        if t.size:
            self.latest_ns = max(self.latest_ns, int(t[-1]))
            self._stream_ns[1] = max(self._stream_ns[1], int(t[-1]))

    def add_fix(self, stamp_ns: int, valid: bool, attitude: ArrayLike, sigma: ArrayLike) -> None:
        """An SRU output; only valid fixes are kept (sigma: (3,) 1σ body, rad)."""
        stamp_ns = int(stamp_ns)
        self.latest_ns = max(self.latest_ns, stamp_ns)
        self._stream_ns[2] = max(self._stream_ns[2], stamp_ns)
        if not valid:
            return  # a status message
        s = np.asarray(sigma, dtype=np.float64).reshape(-1)
        if not (s.shape == (3,) and (s > 0.0).all() and (s <= 1.0).all()):
            return  # a fix whose sigma is damaged (0, NaN, huge)
        last = self._fixes.last_ns
        if last is not None and stamp_ns <= last:
            self._late(2, stamp_ns)  # as history and IRU: only after the held data
            return
        self._fixes.append(stamp_ns, frames.normalize(attitude), s)

    def add_event(
        self, suspend_id: str, start_ns: int, end_ns: int, fix_attitude: ArrayLike
    ) -> None:
        """A reacquisition: the suspend [start, end] ended with the fix at ``end`` (none at
        or before a finished suspend's end: those products are frozen)."""
        if int(end_ns) <= self._last_end_ns:
            self.stale_events += 1
            return
        if any(p.suspend_id == suspend_id and p.end_ns == end_ns for p in self._pending):
            return
        self._pending.append(
            Pending(str(suspend_id), int(start_ns), int(end_ns), frames.normalize(fix_attitude))
        )

    # ------------------------------------------------------------------ outputs
    def advance(self, now_ns: int | None = None) -> list[SuspendProduct]:
        """Finish suspends whose fix window has passed.

        Args:
            now_ns: data time; by default the time every input stream (history, IRU, SRU)
                has reached, so the result never depends on which stream arrived first.
        """
        if not self._pending and self.latest_ns - self._pruned_ns < _PRUNE_EVERY_NS:
            return []  # nothing to finish, and the data held grew by less than a prune step
        clock = list(self._stream_ns)
        if clock[0] == -(2**62) and self._alt.last_ns is not None:
            clock[0] = self._alt.last_ns  # no history at all: the fallback's time instead
        now = min(clock) if now_ns is None else int(now_ns)
        window = int(self.config.reacq_window * NS_PER_S)
        done = [p for p in self._pending if now >= p.end_ns + window]
        out = [x for p in sorted(done, key=lambda p: p.end_ns) for x in self._finish(p)]
        self._pending = [p for p in self._pending if p not in done]
        if done or self.latest_ns - self._pruned_ns >= _PRUNE_EVERY_NS:
            self._prune()
            self._pruned_ns = self.latest_ns
            oldest = min((p.end_ns for p in self._pending), default=now - 2 * window)
            self._breaks = [b for b in self._breaks if b >= oldest]
        return out

    def flush(self) -> list[SuspendProduct]:
        """Finish everything: pending suspends with the fixes so far, and an unended one."""
        products = [
            x for p in sorted(self._pending, key=lambda p: p.end_ns) for x in self._finish(p)
        ]
        self._pending = []
        unended = self._unended()
        if unended is not None:
            products.append(unended)
        return products

    def joint_products(self) -> list[SuspendProduct]:
        """Joint fit of every finished, ended suspend (shared gyro parameters)."""
        ended = [p for p in self.finished if p.fit.reacq is not None and p.fit.suspend_ended]
        if len(ended) < 2:
            return []
        reacqs = [p.fit.reacq for p in ended if p.fit.reacq is not None]
        priors = [p.priors for p in ended]
        fits = fit_joint([p.model for p in ended], reacqs, self.config, priors)
        out = []
        for p, f in zip(ended, fits, strict=True):
            cor = correct(p.model, f, self.config, p.priors)
            report = summarize(f, cor, self.config)
            out.append(
                SuspendProduct(f, cor, report, p.model, fallback=p.fallback, priors=p.priors)
            )
        return out

    def refit(self, suspend_id: str, gyro: GyroPrior) -> SuspendProduct:
        """The next version of the finished suspend ``suspend_id`` (a piece's id for a split
        one) fitted against ``gyro``: same history, θ_reacq and own-state priors; it
        replaces the finished one (:attr:`finished`), its ``changes`` say what changed.

        Raises:
            InputError: when no finished suspend has that id.
        """
        for k, old in enumerate(self.finished):
            if old.fit.suspend_id == suspend_id:
                new = refit(old, gyro, self.config)
                self.finished[k] = new
                return new
        raise InputError(f"no finished suspend {suspend_id!r} to refit")

    def refit_changed(self) -> list[SuspendProduct]:
        """Refit every finished suspend whose gyro prior (:meth:`gyro_prior_for`) is no longer
        the one it was fitted against; the new versions, which replace the finished ones.

        A suspend's own information is not in the prior it is served (leave-one-out), so
        publishing it never changes that prior: no suspend is refitted because of itself.
        Pieces of a split suspend are not among the finished ones and keep their first fit.
        """
        out = []
        for old in list(self.finished):
            new_prior = self.gyro_prior_for(old.information_id, old.fit.end_ns)
            if same_prior(new_prior, old.priors.gyro):
                continue
            if new_prior is None:  # the prior withdrawn: back to the configured one
                continue
            out.append(self.refit(old.fit.suspend_id, new_prior))
        return out

    def gyro_prior_for(self, info_id: str, epoch_ns: int) -> GyroPrior | None:
        """The gyro prior of the suspend ``info_id`` (its information id, "" for none)
        reacquired at ``epoch_ns``: :attr:`gyro_priors`' when set, else :attr:`gyro_prior`."""
        if self.gyro_priors is not None:
            return self.gyro_priors(info_id, int(epoch_ns))
        return self.gyro_prior

    def information(self, suspend_id: str) -> Evidence | None:
        """What the finished suspend ``suspend_id``'s θ_reacq says about the 9 gyro
        parameters (:func:`~.information.suspend_information`; None when it did not end).

        Raises:
            InputError: when no finished suspend has that id.
        """
        for p in self.finished:
            if p.fit.suspend_id == suspend_id:
                return information(p, self.config)
        raise InputError(f"no finished suspend {suspend_id!r}")

    # ------------------------------------------------------------------ internals
    def _history(
        self, start_ns: int, end_ns: int, series: Series | None = None
    ) -> tuple[IntArray, Array]:
        h = self._hist if series is None else series
        t = h.t
        if t.size == 0:
            return t.copy(), np.zeros((0, 4))
        q = h.col(0)
        g = h.col(1)
        sel = (t >= start_ns) & (t <= end_ns) & g
        # The last sample at or before the start anchors the correction's identity.
        before = np.flatnonzero(t <= start_ns)
        if before.size and not sel[before[-1]]:
            sel[before[-1]] = True
        return t[sel], q[sel]

    def _iru(self) -> tuple[IntArray, Array]:
        return self._deltas.t.copy(), self._deltas.col(0).copy()

    def _extend_to(self, t: IntArray, q: Array, end_ns: int) -> tuple[IntArray, Array]:
        """Propagate the history's last sample to ``end_ns`` with the gyro if it stops short."""
        if t.size == 0 or t[-1] >= end_ns:
            return t, q
        it, idl = self._iru()
        if it.size < 2 or it[0] > t[-1] or it[-1] < end_ns:
            return t, q
        d = gyro_rotation(it, idl, int(t[-1]), np.array([end_ns]))[0]
        q_end = frames.normalize(frames.multiply(d, q[-1]))
        return np.append(t, end_ns), np.vstack((q, q_end))

    def mark_break(self, stamp_ns: int) -> None:
        """Input stamped ``stamp_ns`` was left out upstream (e.g. dropped as late by the
        node's reorder window): θ_reacq of a window holding it is measured up to it."""
        self._breaks.append(int(stamp_ns))

    def _late(self, stream: int, stamp_ns: int) -> None:
        """A sample of ``stream`` not after the held data: a break when it is more than
        ``_BREAK_NS`` older than the stream's newest (counted, its stamp noted)."""
        if stamp_ns < self._stream_ns[stream] - _BREAK_NS:
            self.late[stream] += 1
            self._breaks.append(stamp_ns)

    def _gyro_inside(self, series: Series, start_ns: int, end_ns: int) -> bool:
        """Whether ``series`` holds a gyro-only sample in [start, end]."""
        a, b = series.search(start_ns), series.search(end_ns, "right")
        return bool(series.col(1)[a:b].any())

    def _source(self, p: Pending) -> tuple[Series | None, str]:
        """The history to correct for ``p`` (None: the history) and why it is the fallback."""
        label, alt = self.labels
        if self._gyro_inside(self._hist, p.start_ns, p.end_ns) or not alt:
            return None, ""
        if not self._gyro_inside(self._alt, p.start_ns, p.end_ns):
            return None, ""
        none = "no sample" if not len(self._hist) else "no gyro-only sample"
        return self._alt, f"the {label} history has {none} in the suspend: the {alt} corrected"

    def _finish(self, p: Pending) -> list[SuspendProduct]:
        """The products of one ended suspend: one, or one per piece when it is split (none:
        listed in :attr:`unwritten`)."""
        series, fallback = self._source(p)
        products = self._finish_from(p, series, fallback)
        if not products:
            why = self._why(p, series)
            self.unwritten.append(Unwritten(p.suspend_id, p.start_ns, p.end_ns, why))
        return products

    def _why(self, p: Pending, series: Series | None) -> str:
        """Why suspend ``p`` has no products (``series``: the history corrected)."""
        label, alt = self.labels
        if series is None and not self._gyro_inside(self._hist, p.start_ns, p.end_ns):
            also = f" nor the {alt}" if alt else ""
            return f"neither the {label} history{also} has a gyro-only sample in the suspend"
        used = f"the {label} history's" if series is None else f"the {alt}'s"
        return (
            f"{used} samples in the suspend are further apart than "
            f"max_bridge_gap_s = {self.config.max_bridge_gap_s:g} s: no piece to correct"
        )

    def _finish_from(
        self, p: Pending, series: Series | None, fallback: str
    ) -> list[SuspendProduct]:
        t, q = self._history(p.start_ns, p.end_ns, series)
        t, q = self._extend_to(t, q, p.end_ns)
        if t.size < 2:
            return []
        self._last_end_ns = max(self._last_end_ns, p.end_ns)
        limit = int(self.config.max_bridge_gap_s * NS_PER_S)
        ranges = split_at(t, limit)
        cuts = [(int(t[a - 1]), int(t[a])) for a, _ in ranges[1:]]
        flags = [
            Flag("iru_gap_bridged", describe("IRU", h) + " bridged (the history is whole there)")
            for h in holes(self._deltas.t, p.start_ns, p.end_ns)
            if not any(h[0] < hb and h[1] > ha for ha, hb in cuts)
        ]
        if len(ranges) == 1:
            flags += [
                Flag("history_gap_bridged", describe("history", h) + " bridged")
                for h in holes(t, p.start_ns, p.end_ns)
            ]
            hist = SuspendHistory(p.suspend_id, t, q, ended=True)
            start = self._start_prior(series, int(t[0]))
            meas = self._measure(p, t, q)
            info = information_id(p.start_ns)
            product = self._product(hist, meas, self.config, flags, start, info)
            product = replace(product, fallback=fallback)
            self.finished.append(product)
            return [product]
        pieces = self._split(p, t, q, ranges, flags, self._start_prior(series, int(t[0])))
        return [replace(x, fallback=fallback) for x in pieces]

    def _start_prior(self, series: Series | None, stamp_ns: int) -> StartPrior | None:
        """The filter covariance of the corrected history (``series``; None: the history) at
        its sample ``stamp_ns``, when it came with one and it is sound."""
        covs = self._hist_cov if series is None else self._alt_cov
        k = covs.search(stamp_ns, "right") - 1
        if k < 0 or int(covs.t[k]) != stamp_ns:
            return None
        cov = covs.col(0)[k].reshape(6, 6)
        if not np.all(np.diag(cov) > 0.0):
            return None  # no filter knowledge there (e.g. not initialized): the configured
        try:
            return StartPrior(cov, stamp_ns)
        except InputError:
            return None  # damaged (NaN, not PSD): the configured priors

    def _split(
        self,
        p: Pending,
        t: IntArray,
        q: Array,
        ranges: list[tuple[int, int]],
        flags: list[Flag],
        start: StartPrior | None,
    ) -> list[SuspendProduct]:
        """One product per piece between the history's gaps longer than
        ``max_bridge_gap_s``: prior-only before each gap, fitted to θ_reacq after the last
        (``start``: the history's filter covariance at the first sample; later pieces keep
        its bias block, their start attitude prior is widened)."""
        out: list[SuspendProduct] = []
        start_sigma = np.asarray(self.config.start_attitude_sigma, dtype=np.float64)
        for k, (a, b) in enumerate(ranges):
            last = k == len(ranges) - 1
            name = f"{p.suspend_id}_piece{k + 1}"
            gap_before = describe("history", (int(t[a - 1]), int(t[a]))) if k else ""
            gap_after = "" if last else describe("history", (int(t[b - 1]), int(t[b])))
            why = [
                f"{p.suspend_id} split into {len(ranges)} pieces at history gaps longer "
                f"than max_bridge_gap_s = {self.config.max_bridge_gap_s:g} s; piece {k + 1}"
            ]
            if gap_before:
                why.append(f"starts after the {gap_before} (start prior widened)")
            why.append(f"ends at the {gap_after}: prior only" if gap_after else "ends at reacq")
            flag = Flag("suspend_split", ", ".join(why))
            if b - a < 2:
                continue  # one sample: nothing to correct (the flag of the next names it)
            config = replace(self.config, start_attitude_sigma=start_sigma)
            hist = SuspendHistory(name, t[a:b], q[a:b], ended=last)
            meas = self._measure(p, t[a:b], q[a:b]) if last else None
            piece_start = start if (start is None or not k) else start.with_start_sigma(start_sigma)
            info = information_id(p.start_ns)
            product = self._product(hist, meas, config, [*flags, flag], piece_start, info)
            out.append(product)
            end_sigma = float(np.linalg.norm(product.corrected.sigma[-1]))
            start_sigma = np.sqrt(start_sigma**2 + end_sigma**2)
        return out

    def _measure(self, p: Pending, t: IntArray, q: Array) -> ReacqMeasurement:
        """θ_reacq at the history's end from the fixes of the window after it."""
        ft = self._fixes.t
        stop = p.end_ns + int(self.config.reacq_window * NS_PER_S)
        cut = min((b for b in self._breaks if p.end_ns <= b < stop), default=None)
        self._breaks = [b for b in self._breaks if b >= p.end_ns]
        it, idl = self._iru()
        if cut is not None:  # a stream broke in the window: measure up to the break only
            stop = cut
            it, idl = it[it <= cut], idl[it <= cut]
        sel = (ft >= p.end_ns) & (ft <= stop)
        ref = int(t[-1])
        if np.any(sel):
            return estimate_reacquisition(
                ref,
                q[-1],
                ft[sel],
                self._fixes.col(0)[sel],
                self._fixes.col(1)[sel],
                it,
                idl,
                self.config,
                bias=propagation_bias(t, q, it, idl),
            )
        # no fix kept: the event's own fix, with a nominal SRU-class noise
        theta = frames.attitude_error(p.fix_attitude, q[-1])
        return ReacqMeasurement(ref, theta, np.diag([72e-6, 18e-6, 18e-6]) ** 2)

    def _product(
        self,
        hist: SuspendHistory,
        meas: ReacqMeasurement | None,
        config: ReacqConfig,
        flags: list[Flag],
        start: StartPrior | None = None,
        info_id: str = "",
    ) -> SuspendProduct:
        """One suspend's (or piece's) product; ``info_id``: its information id ("" for
        none), named on the product and left out of the gyro prior it is served."""
        gyro = self.gyro_prior_for(info_id, int(hist.stamp_ns[-1]))
        product = make_product(hist, meas, config, tuple(flags), Priors(gyro, start))
        if config is not self.config:
            product = replace(product, fit_config=config)
        if info_id:
            product = replace(product, information_id=info_id)
        return product

    def _unended(self) -> SuspendProduct | None:
        """The gyro-only run after the last reacquisition, if any: prior-only correction
        (of the fallback history's when the history has no gyro-only sample after it)."""
        found = self._unended_run(self._hist)
        series: Series | None = None
        fallback = ""
        label, alt = self.labels
        h = self._hist
        since = h.search(self._last_end_ns, "right")
        if found is None and alt and not h.col(1)[since:].any():
            found = self._unended_run(self._alt)
            series = self._alt
            fallback = (
                f"the {label} history has no gyro-only sample since the last reacquisition: "
                f"the {alt} corrected"
            )
        if found is None:
            return None
        t, q = found
        self._unended_count += 1
        hist = SuspendHistory(f"unended-{self._unended_count}", t, q, ended=False)
        product = self._product(hist, None, self.config, [], self._start_prior(series, int(t[0])))
        return replace(product, fallback=fallback)

    def _unended_run(self, series: Series) -> tuple[IntArray, Array] | None:
        """The last contiguous gyro-only run of ``series`` after the last reacquisition,
        when it is still running and holds 2 samples or more."""
        t = series.t
        if t.size == 0:
            return None
        g = series.col(1)
        if not (g[-1] and t[-1] > self._last_end_ns):
            return None
        star = np.flatnonzero(~g)
        first = int(star[-1]) if star.size else 0
        if t.size - first < 2:
            return None
        return t[first:].copy(), series.col(0)[first:].copy()

    def _prune(self) -> None:
        """Forget data no pending or future suspend needs (keeps memory bounded)."""
        if self._pending:
            keep_from = min(p.start_ns for p in self._pending)
        else:
            keep = self._run_start(self._hist, self._run_first_ns, self._run_last_ns)
            if keep is None:  # the fallback's run is kept when the history has none
                keep = self._run_start(self._alt, *self._alt_run)
            keep_from = self.latest_ns if keep is None else keep
            keep_from = min(keep_from, self.latest_ns - _RETAIN_NS)
        margin = int(10 * NS_PER_S)
        cut = keep_from - margin
        for _, series, _ in self._streams():
            series.drop_before(cut)

    def _run_start(self, h: Series, run_first: int | None, run_last: int | None) -> int | None:
        """Where to keep ``h`` from for its last gyro-only run, [``run_first``, ``run_last``]
        (None: no such run to keep).

        The run (and the sample before it) is kept while it is running or ended less than an
        hour of data ago: its reacquisition event comes from another node and may arrive
        after later history samples. Pruning drops from the front, so the run's last sample
        is still held iff t[0] <= its stamp, and the run's first held sample is the first
        stamp >= the run's first stamp.
        """
        first = h.first_ns
        recent = (
            run_last is not None
            and first is not None
            and first <= run_last
            # running (the history's newest sample is in it: a jump of the other
            # streams' stamps must not drop it), or ended less than an hour ago
            and (run_last == h.last_ns or self.latest_ns - run_last < _RETAIN_NS)
        )
        if not recent or run_first is None or first is None:
            return None
        k = h.search(run_first)
        return int(h.t[k - 1]) if k > 0 else first
