"""The ``reacquisition`` node: back-correct every SID suspend and publish it as a C-kernel.

Subscribes ``/aacs/attitude`` (gnc_msgs/OnboardAttitude) or the EKF's estimates
(``/attitude/history``, gnc_msgs/AttitudeHistory chunks of ``/attitude/estimate``; the
fallback history in onboard mode) — the history being corrected, parameter ``source`` — plus
``/iru/rates`` (gnc_msgs/IruPacket), ``/sru/attitude`` (gnc_msgs/SruFix) and
``/attitude/reacquisition`` (gnc_msgs/ReacquisitionEvent, from the EKF). Publishes
``/attitude/corrected`` (gnc_msgs/CorrectedAttitude chunks with their 1σ) and
``/attitude/reacquisition/fit`` (gnc_msgs/ReacquisitionFit, transient local) and
``/reacquisition/gyro_information`` (gnc_msgs/GyroInformation: what each ended suspend says
about the IRU's scale factors and misalignments), and writes per suspend
``<id>.bc/.csv/.json`` into ``output_dir``, with the continuous history of the
whole bag (``history.bc/.csv/.json``, :mod:`gnc_replay.io.history`) and the run's kernel set
(meta-kernel ``gnc_replay.tm``, :mod:`gnc_replay.io.spice_set`) at the end. Correcting the
onboard history, it also holds the EKF's: a suspend the onboard history has no gyro-only
sample of (no ``/aacs/attitude``, or none flagged gyro-only) is corrected from the EKF's, and
its products say so (``source_fallback``); a suspend neither covers is reported
(``no_products``).

With ``/iru/calibration`` (gnc_msgs/IruCalibration, from the ``iru_calibration`` node)
valid, each suspend is fitted against the calibration's prior for it, leaving its own
information out; when the calibration's revision grows, every finished suspend whose prior
changed is refitted, republished and written as a new version (``<id>.v2.bc/.csv/.json``,
...) whose CK comment says what changed.

For the mission step (:mod:`gnc_replay.mission`: refits without a replay) it also writes
each finished suspend's refit input (``<id>.refit.bin``, :mod:`gnc_replay.io.refit_input`)
and, at the end, ``iru_evidence.store``: the EKF's calibration segments it heard on
``/attitude/calibration`` and every suspend's information it published.

A suspend is finished ``reacq_window`` seconds of data time after its reacquisition, when
the fixes that refine θ_reacq are in. On shutdown (:meth:`ReacquisitionNode.flush`) pending
suspends are finished with the fixes so far and a suspend still in progress is flushed
(prior-only correction, ``suspend_ended = false``). All maths is in
:mod:`gnc_replay.core.reacq`; files in :mod:`gnc_replay.io.ck`.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gnc_msgs.msg import (
    AttitudeHistory,
    CorrectedAttitude,
    EkfCalibration,
    GyroInformation,
    IruCalibration,
    IruPacket,
    OnboardAttitude,
    ReacquisitionEvent,
    ReacquisitionFit,
    SruFix,
)
from rclpy.node import Node

from gnc_replay import params
from gnc_replay.core import mekf  # imported at start-up: it takes ~0.7 s (filterpy)
from gnc_replay.core import reacq as rq
from gnc_replay.core import telemetry as tm
from gnc_replay.core.dedup import DuplicateFilter
from gnc_replay.core.ordering import window_setting
from gnc_replay.core.reacq.products import information
from gnc_replay.core.spec import setting
from gnc_replay.errors import GncReplayError, SampleRejected
from gnc_replay.io import checkpoint as ckpt
from gnc_replay.io import ck, refit_input
from gnc_replay.nodes import cdr, checkpointing, checks, common, flow, ordered, protocol
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.ck_writer import CkWriter
from gnc_replay.nodes.reacq_calibration import (
    CalibrationPriors,
    EvidenceLog,
    product_name,
    suspend_report,
)

SENSOR_QOS = common.sensor_qos(500)
#: Events and fits are rare and matter: late joiners get them.
EVENT_QOS = common.event_qos(50)
CORRECTED_QOS = common.event_qos(1000)
#: Each suspend's information on the IRU state: every item matters, late joiners get them.
INFORMATION_TOPIC = "/reacquisition/gyro_information"
INFORMATION_QOS = common.event_qos(100)
#: The mission-level IRU knowledge (the latest message is all that matters).
CALIBRATION_TOPIC = "/iru/calibration"
CALIBRATION_QOS = common.event_qos(1)


@dataclass(frozen=True, kw_only=True)
class ReacqNodeSettings(params.ResumableSettings):
    """The ``reacquisition`` parameters that are not :class:`~gnc_replay.core.reacq.ReacqConfig`
    fields.

    ``source`` is matched case-insensitively (stored in lower case).
    """

    source: str = setting(
        description="history corrected: onboard (/aacs/attitude) or ekf (/attitude/estimate)",
        choices=("onboard", "ekf"),
    )
    joint_fit: bool = setting(
        description="also fit all suspends jointly at shutdown (shared scale factors)"
    )
    output_dir: str = setting(
        description="directory for CK/SCLK/FK/CSV/JSON per suspend ('' = none)"
    )
    gap_threshold: float = setting(
        description="step starting a new CK interval (0: 4x median step)",
        unit="s",
        low=0.0,
        high=1e6,
    )
    source_bags: str = setting(
        description="the bags replayed, ':'-separated (named with their hash in the CKs' "
        "comments; an import-ck bag's record says the data's clock)"
    )
    spice_kernels: str = setting(
        description="SCLK and frame kernels of the data's real clock, ':'-separated (e.g. "
        "cas00172.tsc:cas_v43.tf): the CKs use that clock and frame; '': the bag's or "
        "simulated ids"
    )
    ck_frame_id: int = setting(
        description="CK frame of spice_kernels' data (0: the bag's, else Cassini's -82000)",
        low=-2147483648,
        high=0,
    )
    chunk_size: int = setting(
        description="samples per /attitude/corrected message", low=1, high=1000000
    )
    quaternion_norm_tolerance: float = checks.norm_tolerance_setting()
    iru_max_samples_per_packet: int = checks.iru_max_samples_setting()
    iru_min_sample_spacing_s: float = checks.iru_min_spacing_setting()
    reorder_window_s: float = window_setting()

    def __post_init__(self) -> None:
        object.__setattr__(self, "source", str(self.source).lower())


class ReacquisitionNode(Node):
    """ROS adapter of :class:`gnc_replay.core.reacq.ReacqPipeline`."""

    def __init__(self, node_name: str = "reacquisition", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = params.node_defaults("reacquisition")
        common.use_sim_time_from_config(self, defaults, kwargs)
        source = "config/reacquisition.yaml"
        self.settings = params.declare_settings(self, ReacqNodeSettings, defaults, source=source)
        self.config = params.declare_settings(self, rq.ReacqConfig, defaults, source=source)
        self.source = self.settings.source
        self.joint = self.settings.joint_fit
        self.output_dir = Path(self.settings.output_dir) if self.settings.output_dir else None
        self.gap_threshold = self.settings.gap_threshold or None
        self.chunk_size = self.settings.chunk_size
        #: the latest /iru/calibration and the leave-one-out priors it serves
        self.calibration = CalibrationPriors(
            lambda line: self.get_logger().warning(f"reacquisition: {line}")
        )
        self.pipeline = self._new_pipeline()
        #: the input streams' unit-norm rule: counts the quantised quaternions it renormalised
        self.norm = tm.UnitNorm(self.settings.quaternion_norm_tolerance)
        self.iru_bounds = checks.iru_bounds(self.settings)
        #: messages of the player's topics already processed: a repeat is dropped
        self.duplicates = DuplicateFilter()
        self.products: list[rq.SuspendProduct] = []
        self.written: list[ck.CkProducts] = []
        self.spice = CkWriter(self)
        self.rejected = 0
        #: SRU fixes left out of theta_reacq as outliers (core.reacq.measurement.outliers)
        self.fix_outliers = 0
        #: products lost (e.g. "output_failed": a write failed), by kind
        self.failures: dict[str, int] = {}
        #: products flagged (a gap bridged, a suspend split), by kind
        self.flagged: dict[str, int] = {}
        self.last_problem = ""
        self._fit_seq = 0
        self._chunk_seq = 0
        self._flushed = False
        self._events_seen: dict[str, int] = {}  # suspend id -> reacquisition stamp, ns
        #: each suspend's CK files, by version (suspend id -> names)
        self._versions: dict[str, list[str]] = {}
        #: the EKF's calibration segments and the suspends' information (iru_evidence.store)
        self.evidence = EvidenceLog()
        #: the history, IRU and SRU streams in header-stamp order
        self.input = ordered.OrderedInput(
            self,
            self.settings.reorder_window_s,
            "reacquisition",
            lambda _, stamp: self.pipeline.mark_break(stamp),  # a hole: θ_reacq up to it
        )

        self.pub_corrected = self.create_publisher(
            CorrectedAttitude, "/attitude/corrected", CORRECTED_QOS
        )
        self.pub_fit = self.create_publisher(
            ReacquisitionFit, "/attitude/reacquisition/fit", EVENT_QOS
        )
        self.pub_information = self.create_publisher(
            GyroInformation, INFORMATION_TOPIC, INFORMATION_QOS
        )
        self.create_subscription(
            IruCalibration, CALIBRATION_TOPIC, self._on_calibration, CALIBRATION_QOS
        )
        self.create_subscription(
            EkfCalibration, "/attitude/calibration", self._on_ekf_calibration, INFORMATION_QOS
        )
        # Player topics only (the estimate comes from the EKF, not the player).
        acked = ["/iru/rates", "/sru/attitude"] + (["/aacs/attitude"] * (self.source == "onboard"))
        upstream = [cdr.HISTORY_TOPIC, "/attitude/reacquisition"]  # from the EKF
        self._ack = flow.acknowledger(self, acked, self.settings.ack_every, upstream)
        if self.source == "onboard":
            self.create_subscription(
                OnboardAttitude,
                "/aacs/attitude",
                flow.acking(self._ack, "/aacs/attitude", self._on_onboard),
                SENSOR_QOS,
                raw=True,  # decoded in conversions (onboard_from_cdr)
            )
        # the EKF's estimates come in chunks (/attitude/history, as bytes): in onboard mode
        # they are the fallback history
        on_history = self._on_fallback if self.source == "onboard" else self._on_history
        self.create_subscription(
            AttitudeHistory, cdr.HISTORY_TOPIC, on_history, SENSOR_QOS, raw=True
        )
        for msg_type, topic, callback in (
            (IruPacket, "/iru/rates", self._on_iru),
            (SruFix, "/sru/attitude", self._on_sru),
        ):
            self.create_subscription(
                msg_type, topic, flow.acking(self._ack, topic, callback), SENSOR_QOS, raw=True
            )
        self.create_subscription(
            ReacquisitionEvent, "/attitude/reacquisition", self._on_event, EVENT_QOS
        )
        self.get_logger().info(
            f"reacquisition: correcting the {self.source} history"
            + (" (the EKF's where it has no gyro-only sample)" if self.source == "onboard" else "")
            + f"; theta_reacq from "
            f"{self.config.reacq_window:g} s of fixes; products in "
            f"{self.output_dir if self.output_dir else '(none)'}"
        )
        self._ckpt = checkpointing.NodeCheckpoint(
            self,
            "reacquisition",
            self.settings.checkpoint_path,
            self.settings.checkpoint_period_s,
            self._ack,
            lambda kind, _stamp_ns, detail: self._fail(kind, detail),
        )
        self._ckpt_newest: list[int] | None = None  # newest stamps in the saved chain
        self._ckpt.resume(self._restore, self._afresh)

    # ------------------------------------------------------------------ checkpoint
    def _restore(self, cp: ckpt.Checkpoint) -> str:
        meta = cp.meta
        self.pipeline.import_state(meta["pipeline"], cp.arrays)
        self._fit_seq = int(meta["fit_seq"])
        self._chunk_seq = int(meta["chunk_seq"])
        self.rejected = int(meta["rejected"])
        self.fix_outliers = int(meta.get("fix_outliers", 0))
        self._events_seen = {str(k): int(v) for k, v in meta["events_seen"].items()}
        self._ckpt_newest = [int(v) for v in meta["pipeline"]["newest_ns"]]
        return f"{len(meta['pipeline']['pending'])} suspend(s) pending"

    def _afresh(self) -> None:
        self.pipeline = self._new_pipeline()
        self._ckpt_newest = None

    def _new_pipeline(self) -> rq.ReacqPipeline:
        """The pipeline, its histories named for the reasons of a suspend left without
        products (the EKF's is the fallback of the onboard one)."""
        if self.source == "onboard":
            labels = ("onboard (/aacs/attitude)", "EKF history (/attitude/estimate)")
        else:
            labels = ("EKF (/attitude/estimate)", "")
        pipeline = rq.ReacqPipeline(self.config, labels)
        pipeline.gyro_priors = self.calibration.prior
        return pipeline

    @property
    def resumes(self) -> list[ckpt.Resume]:
        """The gaps of this node's checkpoint resumes (its products name those inside)."""
        return self._ckpt.resumes

    def _fail(self, kind: str, detail: str) -> None:
        self.failures[kind] = self.failures.get(kind, 0) + 1
        self.last_problem = detail
        self.get_logger().error(f"reacquisition: {detail}")

    def checkpoint(self, topic: str = "", force: bool = False) -> None:
        """Save the state when ``checkpoint_period_s`` of bag time passed (or ``force``).

        Incremental: only samples newer than the saved chain are written, and every
        ``compact_every`` saves the whole (pruned) state replaces the chain.

        Args:
            topic: the player topic being processed (counted as done: its ack follows).
            force: save now.
        """
        pipe = self.pipeline
        now = pipe.latest_ns
        if now < 0 or not self._ckpt.due(now, force):
            return
        full = self._ckpt.wants_full or self._ckpt_newest is None
        state, arrays = pipe.export_state(None if full else self._ckpt_newest)
        meta = {
            "pipeline": state,
            "fit_seq": self._fit_seq,
            "chunk_seq": self._chunk_seq,
            "rejected": self.rejected,
            "fix_outliers": self.fix_outliers,
            "events_seen": self._events_seen,
        }
        if self._ckpt.save(now, meta, arrays, topic, full=full):
            self._ckpt_newest = [int(v) for v in state["newest_ns"]]
        else:
            self._ckpt_newest = None  # the chain may lack this increment: next save is full

    # ------------------------------------------------------------------ callbacks
    def _reject(self, exc: GncReplayError) -> None:
        self.rejected += 1
        self.get_logger().warning(f"reacquisition: {exc}", throttle_duration_sec=5.0)

    def _duplicate(self, topic: str, seq: int, stamp_ns: int) -> bool:
        """Whether a message of ``topic`` (sound: it passed its checks) repeats one already
        processed (then dropped and counted; only a topic's first is logged)."""
        dup = self.duplicates.check(topic, seq, stamp_ns)
        if dup is not None and dup.first:
            self.get_logger().warning(f"reacquisition: {dup.describe()} (further ones counted)")
        return dup is not None

    def _on_onboard(self, data: bytes) -> None:
        try:
            att = cdr.onboard_from_cdr(data, norm=self.norm)
        except SampleRejected as exc:
            self._reject(exc)
            return
        if self._duplicate("/aacs/attitude", att.seq, att.stamp_ns):
            return
        gyro = att.mode == tm.OnboardMode.GYRO_ONLY
        self.spice.onboard.add(att.stamp_ns, att.quaternion, aided=not gyro)
        self._ckpt.resumed(att.stamp_ns)
        history = (att.stamp_ns, att.quaternion, gyro)
        self.input.feed(att.stamp_ns, "/aacs/attitude", self._take_history, history)

    def _take_history(self, sample: tuple[Any, ...]) -> None:
        self.pipeline.add_history(*sample)

    def _estimates(self, data: bytes) -> Iterator[tuple[int, Any, bool, Any]]:
        """The sound estimates of one /attitude/history chunk (stamp, q, gyro-only, 6 × 6
        [δθ, δb] covariance); a damaged chunk, or estimate, is rejected and said."""
        try:
            chunk = cdr.history_from_cdr(data)
        except SampleRejected as exc:
            self._reject(exc)
            return
        for i in range(len(chunk)):
            try:
                yield chunk.sample(i, self.norm)
            except SampleRejected as exc:
                self._reject(exc)

    def _on_history(self, data: bytes) -> None:
        feed, take = self.input.feed, self._take_history
        for sample in self._estimates(data):
            stamp, q, gyro, cov = sample
            self.spice.add_estimate(stamp, q, cov, gyro)
            # with its [dtheta, db] covariance: the start priors of a suspend of this history
            feed(stamp, "/attitude/estimate", take, sample)

    def _on_fallback(self, data: bytes) -> None:
        for stamp, q, gyro, cov in self._estimates(data):
            self.spice.add_estimate(stamp, q, cov, gyro)  # the history's star-aided parts
            self.pipeline.add_fallback(stamp, q, gyro, cov)

    def _on_iru(self, data: bytes) -> None:
        try:
            samples = cdr.iru_from_cdr(data, bounds=self.iru_bounds)
        except SampleRejected as exc:
            self._reject(exc)
            return
        if self._duplicate("/iru/rates", samples.seq, cdr.stamp_raw(data) or 0):
            return
        if not len(samples.stamp_ns):
            return
        self._ckpt.resumed(int(samples.stamp_ns[0]))
        self.input.feed(int(samples.stamp_ns[-1]), "/iru/rates", self._take_iru, samples)
        self._advance()
        self.checkpoint("/iru/rates")

    def _take_iru(self, samples: tm.IruSamples) -> None:
        self.pipeline.add_iru(samples.stamp_ns, samples.delta_angle)

    def _on_sru(self, data: bytes) -> None:
        try:
            fix = cdr.sru_from_cdr(data, norm=self.norm)
        except SampleRejected as exc:
            self._reject(exc)
            return
        if self._duplicate("/sru/attitude", fix.seq, fix.stamp_ns):
            return
        self.input.feed(int(fix.stamp_ns), "/sru/attitude", self._take_fix, fix)
        self._advance()

    def _take_fix(self, fix: tm.SruFix) -> None:
        self.pipeline.add_fix(fix.stamp_ns, fix.valid, fix.quaternion, fix.sigma)

    def _on_event(self, msg: ReacquisitionEvent) -> None:
        try:
            r: mekf.Reacquisition = cv.reacquisition_from_msg(msg, norm=self.norm)
        except SampleRejected as exc:
            self._reject(exc)
            return
        seen = self._events_seen.get(r.suspend_id)
        if seen is not None:
            if seen != r.suspend_end_ns:  # e.g. an EKF restarted from before it re-detected it
                self.get_logger().warning(
                    f"reacquisition: {r.suspend_id} reported again (end {r.suspend_end_ns} ns, "
                    f"first {seen} ns): the first is kept"
                )
            return
        self._events_seen[r.suspend_id] = r.suspend_end_ns
        self.get_logger().info(
            f"reacquisition: {r.suspend_id} ended after {r.duration_s:.1f} s; fitting after "
            f"{self.config.reacq_window:g} s of fixes"
        )
        self.pipeline.add_event(
            r.suspend_id, r.suspend_start_ns, r.suspend_end_ns, r.fix_quaternion
        )
        self._advance()

    def _on_calibration(self, msg: IruCalibration) -> None:
        """A new /iru/calibration: suspends finished from now on are fitted against it, and
        every finished one whose prior changed is refitted and written as a new version."""
        try:
            newer = self.calibration.take(msg)
        except SampleRejected as exc:
            self._reject(exc)
            return
        if not newer or self._flushed:
            return
        try:
            refits = self.pipeline.refit_changed()
        except GncReplayError as exc:
            self._reject(exc)
            return
        for product in refits:
            self.get_logger().info(f"reacquisition: {product.fit.suspend_id}: {product.changes}")
            self._emit(product)

    def _on_ekf_calibration(self, msg: EkfCalibration) -> None:
        """An EKF calibration segment: recorded for ``iru_evidence.store``."""
        try:
            self.evidence.add(cv.ekf_calibration_from_msg(msg).evidence())
        except (GncReplayError, ValueError) as exc:
            self._reject(GncReplayError(f"/attitude/calibration: {exc}"))

    # ------------------------------------------------------------------ outputs
    def _advance(self) -> None:
        try:
            done = self.pipeline.advance()
        except GncReplayError as exc:
            self._reject(exc)
            return
        if not done and not self.pipeline.unwritten:
            return  # the usual sample
        for product in done:
            self._emit(product)
        self._unwritten()
        if done:
            self._ckpt.save_next()  # save the state without that suspend at once

    def _unwritten(self) -> None:
        """Report each suspend the pipeline finished without products (``no_products``)."""
        for u in self.pipeline.unwritten:
            self._fail(
                "no_products",
                f"{u.suspend_id} (t={u.start_ns / tm.NS_PER_S:.3f} to "
                f"{u.end_ns / tm.NS_PER_S:.3f} s): nothing corrected, no products written: "
                f"{u.reason}",
            )
        self.pipeline.unwritten.clear()

    def _emit(self, product: rq.SuspendProduct, suffix: str = "") -> None:
        """Write, publish and report one product (``suffix``: a joint fit's; a later
        version is reported once, as its first was)."""
        fit, cor = product.fit, product.corrected
        self.products.append(product)
        rep = product.report
        first = not suffix and product.version == 1
        left_out = fit.reacq.left_out_ns if fit.reacq is not None else ()
        if left_out and first:
            self._left_out(fit.suspend_id, left_out, fit.reacq.n_fixes if fit.reacq else 0)
        if product.fallback and first:
            self.get_logger().warning(f"reacquisition: {fit.suspend_id}: {product.fallback}")
        for flag in product.flags if product.version == 1 else ():
            self.flagged[flag.kind] = self.flagged.get(flag.kind, 0) + 1
            self.last_problem = f"{fit.suspend_id}{suffix}: {flag}"
            self.get_logger().warning(f"reacquisition: {self.last_problem}")
        self.get_logger().info(
            f"reacquisition: {fit.suspend_id}{suffix} {fit.method.name.lower()}"
            f"{'' if fit.suspend_ended else ' (suspend did not end: prior only)'}: "
            f"|theta_reacq| {rep.reacq_magnitude * 1e3:.3f} mrad, fit residual "
            f"{rep.fit_residual * 1e3:.4f} mrad, max 1-sigma {rep.max_sigma * 1e3:.4f} mrad "
            f"({rep.mag_corrected_1sigma_nt:.2f} nT at {rep.field_magnitude_nt:g} nT)"
        )
        if self.output_dir is None:
            self._publish(product, first)
            return
        extra: dict[str, Any] = {"source": self.source}
        if product.fallback:  # only then, so that the products of clean data keep their layout
            extra["source"] = "ekf"
            extra["source_fallback"] = product.fallback
        extra["suspend_start_ns"] = fit.start_ns
        extra["suspend_end_ns"] = fit.end_ns
        if left_out:  # only then, so that the products of clean data keep their layout
            extra["reacq_fixes_left_out_ns"] = list(left_out)
        gaps = [
            g for g in self.resumes if g.resume_ns >= fit.start_ns and g.checkpoint_ns <= fit.end_ns
        ]
        if gaps:  # this node was restarted inside the suspend: its data there has a hole
            extra["interruptions"] = [
                {
                    "node": "reacquisition",
                    "lost_from_ns": g.checkpoint_ns,
                    "lost_to_ns": g.resume_ns,
                }
                for g in gaps
            ]
        base = f"{fit.suspend_id}{suffix}"
        name = product_name(base, product.version)
        versions = [*self._versions.get(base, []), f"{name}.bc"]
        report = suspend_report(product, extra, self.calibration.revision, versions)
        try:
            written = self.spice.write_suspend(name, cor, report, product.version)
            if fit.reacq is not None and any(p is product for p in self.pipeline.finished):
                refit_input.write(
                    self.output_dir,
                    product,
                    self.config,
                    versions=versions,
                    report_extra=extra,
                    clock=self.spice.clock,
                    sources=self.spice.sources,
                    gap_threshold=self.gap_threshold,
                )
        except GncReplayError as exc:
            for part in self.output_dir.glob(f"{name}.*"):  # no half-written product stays
                part.unlink(missing_ok=True)
            self._fail("output_failed", f"products of {name} not written: {exc}")
        else:
            self.written.append(written)
            self._versions[base] = versions
        self._publish(product, first)

    def _left_out(self, suspend_id: str, stamps: tuple[int, ...], used: int) -> None:
        """Report the fixes after a reacquisition that theta_reacq left out as outliers."""
        self.fix_outliers += len(stamps)
        at = ", ".join(f"t={t / tm.NS_PER_S:.3f} s" for t in stamps[:5])
        more = f" and {len(stamps) - 5} more" if len(stamps) > 5 else ""
        self.last_problem = (
            f"{len(stamps)} /sru/attitude fix(es) after the reacquisition of {suspend_id} "
            f"({at}{more}) left out of theta_reacq: they disagree with the fixes around "
            f"them (star misidentification?); {used} fix(es) used"
        )
        self.get_logger().warning(f"reacquisition: {self.last_problem}")

    def _publish(self, product: rq.SuspendProduct, information_too: bool = False) -> None:
        """Publish the corrected chunks and the fit (after the files: those come first),
        with ``information_too`` the suspend's information on the IRU state (once per
        suspend: a refit does not change it; recorded for ``iru_evidence.store`` too)."""
        fit, cor = product.fit, product.corrected
        item = self._information(product) if information_too else None
        if not self.context.ok():
            return  # shutting down: the files are written, nobody is listening
        stamp = int(cor.stamp_ns[-1])
        for chunk in cv.reacq_corrected_to_msgs(cor, self._chunk_seq + 1, self.chunk_size):
            self._chunk_seq += 1
            self.pub_corrected.publish(chunk)
        self._fit_seq += 1
        source = "ekf" if product.fallback else self.source
        self.pub_fit.publish(cv.reacq_fit_to_msg(fit, self._fit_seq, stamp, source))
        if item is not None:
            self.pub_information.publish(cv.gyro_information_to_msg(item))

    def _information(self, product: rq.SuspendProduct) -> Any:
        """The suspend's information on the IRU state, recorded (None: it did not end, it
        has no information id, or the information cannot be computed)."""
        if not product.information_id:
            return None
        try:
            item = information(product, self.config)
        except GncReplayError as exc:
            self.get_logger().warning(
                f"reacquisition: {product.fit.suspend_id}: no information: {exc}"
            )
            return None
        if item is not None:  # None: the suspend did not end
            self.evidence.add(item)
        return item

    def flush(self) -> None:
        """Finish everything (end of a replay): pending, unended and, if asked, joint fits."""
        if self._flushed:
            return
        self._flushed = True
        for line in self.duplicates.summary():
            self.get_logger().warning(f"reacquisition: {line}")
        if self.norm.renormalised:
            self.get_logger().info(
                f"reacquisition: {self.norm.renormalised} quantised quaternion(s) renormalised "
                f"(|q| - 1 up to {self.norm.largest_offset:.3g}, tolerance "
                f"{self.norm.tolerance:.3g})"
            )
        self.input.drain()
        try:
            for product in self.pipeline.flush():
                self._emit(product)
            self._unwritten()
            if self.joint:
                for product in self.pipeline.joint_products():
                    self._emit(product, suffix="_joint")
        except GncReplayError as exc:
            self.get_logger().error(f"reacquisition: flush failed: {exc}")
        self.spice.finish()
        if self.output_dir is not None:
            try:
                self.evidence.write(self.output_dir)
            except GncReplayError as exc:
                self._fail("output_failed", f"{exc}")

    # ------------------------------------------------------------------ graph protocol
    @property
    def acks_player(self) -> bool:
        """The node acknowledges the player messages it processed (``ack_every`` > 0)."""
        return self._ack is not None

    def rejections(self) -> dict[str, int]:
        """Nonzero counts of lost products by kind, of flagged products by kind, of rejected
        input as ``rejected``, of late input, and of fixes left out of theta_reacq as
        ``fix_outlier``."""
        out = {
            **protocol.nonzero(self.failures),
            **protocol.nonzero(self.flagged),
            **self.input.rejections(),
        }
        if self.rejected:
            out["rejected"] = self.rejected
        if self.fix_outliers:
            out["fix_outlier"] = self.fix_outliers
        out.update({f"duplicate {t}": n for t, n in self.duplicates.counts.items()})
        history = "/aacs/attitude" if self.source == "onboard" else "/attitude/estimate"
        for topic, n in zip(
            (history, "/iru/rates", "/sru/attitude"), self.pipeline.late, strict=True
        ):
            if n:  # samples older than their stream's newest: left out, the window cut
                out[f"late {topic}"] = n
        if self.pipeline.stale_events:
            out["stale_event"] = self.pipeline.stale_events
        return out

    def last_rejection(self) -> str:
        """The last lost product, checkpoint problem, flagged product, left-out fix or late
        input described; "" when none."""
        return self.last_problem or self.input.last_late

    def open_suspend_start_ns(self) -> int | None:
        """Always None: an open suspend is the EKF's to report."""
        return None

    def destroy_node(self) -> None:
        """Flush (nothing is lost if the graph stops mid-suspend), then destroy."""
        self.flush()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the node alone (the same as ``gnc-replay node reacquisition``)."""
    return common.main_for("reacquisition", args)


if __name__ == "__main__":
    sys.exit(main())
