"""Soak: the Grand Finale suite replayed again and again in ONE long-lived process.

A load test. Each pass replays every suite bag (``bags/rev27*``, ``bags/rev28*``)
exactly as ``gnc-replay run`` does in-process: a fresh rclpy context, the player under
``--max`` with the graph's flow control, EKF → reacquisition → ΔV on one EventsExecutor,
the products (C-kernels, ΔV files) written, then ``report.summarize`` (with the plots unless
``--no-plots``). Nothing is shared between passes but the process, so whatever a pass
leaves behind (DDS participants, rclpy handles, SPICE kernel pool entries, matplotlib
figures, caches) accumulates in the resident set.

Figures printed:

* RSS sampled every ``--sample-s`` seconds (``/proc/self/statm``, or psutil when installed)
  by a background thread; after ``--warmup-min`` minutes the least-squares slope in MiB/h,
  with the RSS at the end of the warm-up and at the end, and the slope of the per-pass
  RSS at the end of each pass (the same point of every cycle: less sawtooth).
* Throughput: messages played / wall second, per pass (every pass has the same mix) and
  per ``--window-min`` window of wall time; the last/first ratio of each.
* CPU throughput: messages per CPU second of this process, per pass, and the slope of the
  CPU seconds a pass takes. A pass costs the same CPU whatever else the machine runs, so
  this separates the code slowing down from the machine doing so; beside it, the cores
  stolen by the hypervisor and used by other processes over the soak (/proc/stat).
* Every pass is checked: the same message count, every message acknowledged by every node
  (a problem of the run otherwise), the same number of suspends and ΔV events.

``--minutes`` (30) is the wall time to keep starting passes; the last pass runs to its end.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import least_squares_slope, rss_bytes

REPO = Path(__file__).resolve().parents[1]
SUITE = ("rev27*", "rev28*")
MIB = 1024.0 * 1024.0


@dataclass
class Pass:
    """One replay of the whole suite."""

    index: int
    start_s: float
    end_s: float
    sent: int
    suspends: int
    dv_events: int
    problems: list[str] = field(default_factory=list)
    rss_end: int = 0
    heap_end: int | None = None
    parts_end: dict[str, int] = field(default_factory=dict)
    blocks_end: int = 0
    #: Python allocator arenas at the end, and their high-water mark so far
    arenas_end: tuple[int, int] | None = None
    #: anonymous memory at the end per kind of mapping (:func:`anon_mappings`), bytes
    anon_end: dict[str, int] = field(default_factory=dict)
    #: CPU seconds over the pass: this process (all threads), the machine's stolen time
    #: (hypervisor), and every other process's busy time (:func:`machine_cpu`)
    cpu_s: float = 0.0
    steal_s: float = 0.0
    others_s: float = 0.0

    @property
    def rate(self) -> float:
        """Messages per wall second over the pass (replay plus summary)."""
        return self.sent / (self.end_s - self.start_s)

    @property
    def cpu_rate(self) -> float:
        """Messages per CPU second of this process: steady when the code's cost per pass
        is, whatever else the machine runs."""
        return self.sent / self.cpu_s if self.cpu_s > 0 else float("nan")


class Sampler:
    """Samples the process RSS every ``period`` seconds on a daemon thread."""

    def __init__(self, period: float, t0: float) -> None:
        self.period, self.t0 = period, t0
        self.samples: list[tuple[float, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rss-sampler", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while True:
            self.samples.append((time.monotonic() - self.t0, rss_bytes()))
            if self._stop.wait(self.period):
                return

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def suite_bags() -> list[Path]:
    root = REPO / "bags"
    found = sorted({p for pat in SUITE for p in root.glob(pat) if (p / "metadata.yaml").exists()})
    if not found:
        raise SystemExit(f"no Grand Finale bags ({', '.join(SUITE)}) in {root}; run 'make bags'")
    return found


def one_pass(
    index: int, bags: list[Path], out: Path, domain_id: int, plots: bool, t0: float
) -> Pass:
    """Replay every bag through the graph and summarize it, as ``gnc-replay run`` does."""
    from gnc_replay import heap, report
    from gnc_replay.errors import GncReplayError
    from gnc_replay.graph import in_process, outcome
    from gnc_replay.verbs import run as run_verb

    parser = argparse.ArgumentParser()
    run_verb.add_arguments(parser)
    args = parser.parse_args([] if plots else ["--no-plots"])
    start = time.monotonic() - t0
    cpu0, machine0 = time.process_time(), machine_cpu()
    sent = suspends = events = 0
    problems: list[str] = []
    for bag in bags:
        unit = outcome.ReplayUnit(bag.name, (bag,), out / bag.name)
        try:
            result = in_process.replay_in_process(unit, args, domain_id)
        except GncReplayError as exc:
            result = outcome.ReplayOutcome(problems=(str(exc),))
        heap.release()  # as gnc-replay run does: the replay's garbage before the summary
        summary = report.summarize(unit.name, bag, unit.out, plots=plots)
        sent += result.sent
        suspends += len(summary.suspends)
        events += len(summary.dv_events)
        problems += [f"{bag.name}: {p}" for p in [*result.problems, *summary.problems]]
        problems += [f"{bag.name}: {k}: {v}" for k, v in sorted(result.rejected.items())]
        heap.release()  # as gnc-replay run does after each bag
    end = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    machine1 = machine_cpu()
    return Pass(
        index,
        start,
        end,
        sent,
        suspends,
        events,
        problems,
        rss_bytes(),
        heap.in_use_bytes(),
        rss_parts(),
        sys.getallocatedblocks(),
        pymalloc_arenas(),
        cpu_s=cpu,
        steal_s=machine1[1] - machine0[1],
        others_s=max(0.0, machine1[0] - machine0[0] - cpu),
    )


def machine_cpu() -> tuple[float, float]:
    """(busy, stolen) CPU seconds of the whole machine since boot, all cores (the ``cpu``
    line of /proc/stat: busy is user + nice + system + irq + softirq; stolen is the time a
    hypervisor ran someone else while this machine wanted to run); zeros off Linux."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return 0.0, 0.0
    hz = os.sysconf("SC_CLK_TCK")
    user, nice, system, _idle, _iowait, irq, softirq, steal = fields
    return (user + nice + system + irq + softirq) / hz, steal / hz


GLIBC_HEAP_ALIGN = 64 * 1024 * 1024  # HEAP_MAX_SIZE of a 64-bit glibc: thread arenas' heaps


def anon_mappings() -> dict[int, tuple[int, str, int]]:
    """Anonymous memory (smaps ``Anonymous:``) per mapping of /proc/self/smaps, by start.

    Kinds: ``brk`` (glibc's main arena, ``[heap]``), ``thread-heap`` (a glibc thread
    arena's heap: writable, without a file, on a 64 MiB boundary), ``stack`` (``[stack]``
    or a writable mapping right above a 4 KiB guard page: a thread stack), ``file``
    (copied-on-write pages of files: libraries' data), ``other`` (everything else:
    Python's 1 MiB allocator arenas, large malloc blocks, numpy data; the kernel merges
    adjacent ones into one mapping). Mappings without anonymous pages are left out.
    """
    found: dict[int, tuple[int, str, int]] = {}
    prev_guard_end = -1
    start = size = 0
    kind = ""
    try:
        with open("/proc/self/smaps") as f:
            for line in f:
                head = line.split()
                if "-" in head[0] and len(head) >= 5 and ":" in head[3]:
                    lo, hi = (int(x, 16) for x in head[0].split("-"))
                    perms, name = head[1], head[5] if len(head) > 5 else ""
                    start, size = lo, hi - lo
                    if name == "[heap]":
                        kind = "brk"
                    elif name == "[stack]" or (not name and prev_guard_end == lo):
                        kind = "stack"
                    elif name:
                        kind = "file"
                    elif lo % GLIBC_HEAP_ALIGN == 0 and perms.startswith("rw"):
                        kind = "thread-heap"
                    else:
                        kind = "other"
                    prev_guard_end = hi if perms == "---p" and hi - lo == 4096 else -1
                elif head[0] == "Anonymous:" and int(head[1]) > 0:
                    found[start] = (size, kind, int(head[1]) * 1024)
    except OSError:
        pass
    return found


def maps_by_kind(maps: dict[int, tuple[int, str, int]]) -> dict[str, int]:
    """RSS bytes per kind of :func:`anon_mappings`."""
    out: dict[str, int] = {}
    for _, kind, rss in maps.values():
        out[kind] = out.get(kind, 0) + rss
    return out


def maps_moved(
    before: dict[int, tuple[int, str, int]], after: dict[int, tuple[int, str, int]], at_least: int
) -> list[str]:
    """The mappings whose RSS changed by ``at_least`` bytes or more (new, gone, grown)."""
    lines = []
    for start in sorted(set(before) | set(after)):
        b = before.get(start, (0, "", 0))
        a = after.get(start, (0, "", 0))
        if abs(a[2] - b[2]) >= at_least:
            size, kind = (a[0], a[1]) if a[1] else (b[0], b[1])
            lines.append(
                f"{start:#x} {kind} size {size / MIB:.1f} MiB: RSS {b[2] / MIB:.1f} -> "
                f"{a[2] / MIB:.1f} MiB"
            )
    return lines


def pymalloc_arenas() -> tuple[int, int] | None:
    """(arenas held now, high-water mark) of Python's small-object allocator (1 MiB each
    in CPython 3.10+), from ``sys._debugmallocstats`` (which writes to file descriptor 2:
    caught in a temporary file for the moment it takes); None when the interpreter does
    not say."""
    with tempfile.TemporaryFile() as f:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(f.fileno(), 2)
            sys._debugmallocstats()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        f.seek(0)
        text = f.read().decode(errors="replace")
    found: dict[str, int] = {}
    for line in text.splitlines():
        for key in ("arenas allocated current", "arenas highwater mark"):
            if key in line:
                found[key] = int(line.split("=")[-1].strip().replace(",", ""))
    if len(found) < 2:
        return None
    return found["arenas allocated current"], found["arenas highwater mark"]


def rss_parts() -> dict[str, int]:
    """The resident set split as the kernel counts it: anonymous, file-backed, shared
    memory (``RssAnon``, ``RssFile``, ``RssShmem`` of /proc/self/status), bytes."""
    parts: dict[str, int] = {}
    try:
        with open("/proc/self/status") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key in ("RssAnon", "RssFile", "RssShmem"):
                    parts[key[3:].lower()] = int(value.split()[0]) * 1024
    except OSError:
        pass
    return parts


def windows(passes: list[Pass], width_s: float) -> list[tuple[float, float, float]]:
    """Messages per wall second in consecutive windows of ``width_s`` (start, end, rate).

    A pass's messages are spread evenly over its wall time; the last, partial window is
    dropped when it is shorter than half a window.
    """
    if not passes:
        return []
    end = passes[-1].end_s
    out: list[tuple[float, float, float]] = []
    lo = passes[0].start_s
    while lo < end:
        hi = min(lo + width_s, end)
        if hi - lo < width_s / 2 and out:
            break
        n = sum(
            p.sent * max(0.0, min(hi, p.end_s) - max(lo, p.start_s)) / (p.end_s - p.start_s)
            for p in passes
        )
        out.append((lo, hi, n / (hi - lo)))
        lo = hi
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="soak length (30)")
    parser.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period (5)")
    parser.add_argument("--warmup-min", type=float, default=3.0, help="excluded from the slope")
    parser.add_argument("--window-min", type=float, default=5.0, help="throughput window (5)")
    parser.add_argument("--no-plots", action="store_true", help="summaries without PNG plots")
    parser.add_argument("--bag", action="append", type=Path, help="bags instead of the suite")
    parser.add_argument("--csv", type=Path, help="write the RSS samples (t_s, rss_mib) here")
    parser.add_argument(
        "--objects", action="store_true", help="after each pass: Python object types that grew"
    )
    parser.add_argument(
        "--tracemalloc",
        type=int,
        default=0,
        metavar="FRAMES",
        help="trace Python-domain allocations (objects, buffers, numpy data) with FRAMES "
        "frames; after each pass print the tracebacks whose memory grew most since the "
        "end of the warm-up (slow: for locating growth, not for the figures)",
    )
    opts = parser.parse_args(argv)

    from gnc_replay import rosenv

    env = rosenv.configure()
    bags = [Path(b) for b in opts.bag] if opts.bag else suite_bags()
    print(
        f"soak: {', '.join(b.name for b in bags)} looped for {opts.minutes:g} min in one "
        f"process (pid {os.getpid()}), --max, in-process graph, plots "
        f"{'off' if opts.no_plots else 'on'}; RSS every {opts.sample_s:g} s",
        flush=True,
    )
    tracer = Tracer(opts.tracemalloc, opts.warmup_min * 60.0) if opts.tracemalloc else None
    t0 = time.monotonic()
    sampler = Sampler(opts.sample_s, t0)
    sampler.start()
    passes: list[Pass] = []
    census: dict[str, int] = {}
    #: the mappings at the end of the last pass only (a copy per pass would itself grow)
    maps: dict[int, tuple[int, str, int]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_soak_") as tmp:
        while time.monotonic() - t0 < opts.minutes * 60.0:
            p = one_pass(len(passes), bags, Path(tmp), env.domain_id, not opts.no_plots, t0)
            passes.append(p)
            now = anon_mappings()
            p.anon_end = maps_by_kind(now)
            print(
                f"  pass {p.index:3d}: t={p.end_s / 60:5.1f} min  {p.sent} messages in "
                f"{p.end_s - p.start_s:5.1f} s = {p.rate:6.0f} msg/s  RSS "
                f"{p.rss_end / MIB:7.1f} MiB  heap in use "
                + (f"{p.heap_end / MIB:6.1f} MiB" if p.heap_end is not None else "n/a")
                + "".join(f" {k} {v / MIB:.1f}" for k, v in p.parts_end.items())
                + f" blocks {p.blocks_end}"
                + (
                    f" arenas {p.arenas_end[0]} (peak {p.arenas_end[1]})"
                    if p.arenas_end is not None
                    else ""
                )
                + "  anon "
                + " ".join(f"{k} {v / MIB:.1f}" for k, v in sorted(p.anon_end.items()))
                + f"  cpu {p.cpu_s:.1f} s ({p.cpu_rate:.0f} msg/cpu-s) steal {p.steal_s:.1f} s "
                f"others {p.others_s:.1f} s"
                + f"  suspends {p.suspends} dV events {p.dv_events}"
                + (f"  PROBLEMS: {p.problems}" if p.problems else ""),
                flush=True,
            )
            for line in maps_moved(maps, now, 2 * 1024 * 1024) if maps else ():
                print(f"    mapping {line}", flush=True)
            maps = now
            if opts.objects:
                census = grown_objects(census)
            if tracer is not None:
                tracer.after_pass(p.end_s)
    sampler.stop()
    if opts.csv:
        opts.csv.write_text(
            "t_s,rss_mib\n" + "".join(f"{t:.1f},{r / MIB:.2f}\n" for t, r in sampler.samples)
        )
    report(passes, sampler.samples, opts)
    return 0 if passes and not any(p.problems for p in passes) else 1


def grown_objects(before: dict[str, int]) -> dict[str, int]:
    """Print the object types whose live count grew since ``before``; return the census."""
    import collections
    import gc

    gc.collect()
    now = dict(collections.Counter(type(o).__qualname__ for o in gc.get_objects()))
    if before:
        grew = sorted(
            ((n - before.get(k, 0), k) for k, n in now.items() if n > before.get(k, 0)),
            reverse=True,
        )[:8]
        print("    objects grown: " + ", ".join(f"{k} +{d}" for d, k in grew), flush=True)
    return now


class Tracer:
    """tracemalloc over the soak: a baseline snapshot at the end of the warm-up, then,
    after each pass, the traced total and the tracebacks that grew most since."""

    def __init__(self, frames: int, warm_s: float, top: int = 6) -> None:
        import tracemalloc

        self.tm, self.warm_s, self.top = tracemalloc, warm_s, top
        self.base: Any = None
        tracemalloc.start(frames)

    def after_pass(self, t_s: float) -> None:
        import gc

        gc.collect()
        traced, _ = self.tm.get_traced_memory()
        if t_s < self.warm_s:
            print(f"    traced {traced / MIB:.2f} MiB (warm-up)", flush=True)
            return
        snap = self.tm.take_snapshot().filter_traces(
            [self.tm.Filter(False, self.tm.__file__), self.tm.Filter(False, __file__)]
        )
        if self.base is None:
            self.base = snap
            print(f"    traced {traced / MIB:.2f} MiB: baseline", flush=True)
            return
        diffs = [d for d in snap.compare_to(self.base, "traceback") if d.size_diff > 0]
        diffs.sort(key=lambda d: d.size_diff, reverse=True)
        print(f"    traced {traced / MIB:.2f} MiB; grown since the baseline:", flush=True)
        for d in diffs[: self.top]:
            where = " <- ".join(
                f"{Path(f.filename).name}:{f.lineno}" for f in reversed(d.traceback)
            )
            print(f"      +{d.size_diff / 1024:8.1f} KiB +{d.count_diff:5d} blocks  {where}")
        sys.stdout.flush()


def report(passes: list[Pass], samples: list[tuple[float, int]], opts: argparse.Namespace) -> None:
    """Print the RSS slope and the throughput figures."""
    warm = opts.warmup_min * 60.0
    total = passes[-1].end_s if passes else 0.0
    print(f"\nsoak: {len(passes)} passes in {total / 60:.1f} min")
    after = [(t, r) for t, r in samples if t >= warm]
    if len(after) >= 3:
        slope = least_squares_slope([t for t, _ in after], [r / MIB for _, r in after]) * 3600
        print(
            f"RSS: {after[0][1] / MIB:.1f} MiB after the {opts.warmup_min:g}-min warm-up, "
            f"{after[-1][1] / MIB:.1f} MiB at the end, max {max(r for _, r in samples) / MIB:.1f}"
            f" MiB; least-squares slope {slope:+.2f} MiB/h over {len(after)} samples "
            f"({(after[-1][0] - after[0][0]) / 60:.1f} min)"
        )
    else:
        print("RSS: too few samples after the warm-up for a slope")
    ends = [p for p in passes if p.end_s >= warm]
    if len(ends) >= 3:
        slope = least_squares_slope([p.end_s for p in ends], [p.rss_end / MIB for p in ends]) * 3600
        print(f"RSS at the end of each pass after the warm-up: slope {slope:+.2f} MiB/h")
        half = [p for p in ends if p.end_s >= (ends[0].end_s + ends[-1].end_s) / 2]
        if len(half) >= 3:
            rss = [p.rss_end / MIB for p in half]
            slope = least_squares_slope([p.end_s for p in half], rss) * 3600
            heaps_h = [p.heap_end / MIB for p in half if p.heap_end is not None]
            print(
                f"  last half ({len(half)} passes from {half[0].end_s / 60:.1f} min; a leak shows "
                f"in every window, a warm-up or a one-time step does not): RSS "
                f"{min(rss):.1f}-{max(rss):.1f} MiB, slope {slope:+.2f} MiB/h"
                + (
                    f"; C heap {min(heaps_h):.2f}-{max(heaps_h):.2f} MiB, slope "
                    f"{least_squares_slope([p.end_s for p in half], heaps_h) * 3600:+.2f} MiB/h"
                    if len(heaps_h) == len(half)
                    else ""
                )
            )
            late = [(t, r / MIB) for t, r in samples if t >= half[0].start_s]
            if len(late) >= 3:
                print(
                    f"  last half: RSS samples (within passes too): slope "
                    f"{least_squares_slope([t for t, _ in late], [r for _, r in late]) * 3600:+.2f}"
                    f" MiB/h over {len(late)} samples"
                )
            ts = [p.end_s for p in half]
            blocks_h = [float(p.blocks_end) for p in half]
            held_h = [float(p.arenas_end[0]) for p in half if p.arenas_end is not None]
            print(
                f"  last half: Python blocks {blocks_h[0]:.0f} -> {blocks_h[-1]:.0f}, slope "
                f"{least_squares_slope(ts, blocks_h) * 3600:+.0f} blocks/h"
                + (
                    f"; arenas {min(held_h):.0f}-{max(held_h):.0f}, slope "
                    f"{least_squares_slope(ts, held_h) * 3600:+.1f} arenas/h"
                    if len(held_h) == len(half)
                    else ""
                )
            )
        heaps = [(p.end_s, p.heap_end / MIB) for p in ends if p.heap_end is not None]
        if len(heaps) >= 3:
            slope = least_squares_slope([t for t, _ in heaps], [h for _, h in heaps]) * 3600
            print(
                f"C heap in use at the end of each pass (mallinfo2): {heaps[0][1]:.1f} -> "
                f"{heaps[-1][1]:.1f} MiB, slope {slope:+.2f} MiB/h"
            )
        blocks = [float(p.blocks_end) for p in ends]
        slope = least_squares_slope([p.end_s for p in ends], blocks) * 3600
        print(
            f"live Python allocator blocks at pass ends (sys.getallocatedblocks): "
            f"{blocks[0]:.0f} -> {blocks[-1]:.0f}, slope {slope:+.0f} blocks/h"
        )
        arenas = [(p.end_s, p.arenas_end) for p in ends if p.arenas_end is not None]
        if len(arenas) >= 3:
            held = [float(a[0]) for _, a in arenas]
            slope = least_squares_slope([t for t, _ in arenas], held) * 3600
            print(
                f"Python allocator arenas at pass ends (1 MiB each): {held[0]:.0f} -> "
                f"{held[-1]:.0f} (min {min(held):.0f}, max {max(held):.0f}), slope "
                f"{slope:+.1f} arenas/h; high-water mark {arenas[0][1][1]} -> {arenas[-1][1][1]}"
            )
        for key in ends[0].parts_end:
            ys = [p.parts_end.get(key, 0) / MIB for p in ends]
            slope = least_squares_slope([p.end_s for p in ends], ys) * 3600
            print(
                f"  RSS {key} at pass ends: {ys[0]:.1f} -> {ys[-1]:.1f} MiB, "
                f"slope {slope:+.2f} MiB/h"
            )
        kinds = sorted({k for p in ends for k in p.anon_end})
        for kind in kinds:
            ys = [p.anon_end.get(kind, 0) / MIB for p in ends]
            slope = least_squares_slope([p.end_s for p in ends], ys) * 3600
            print(
                f"  anonymous {kind} mappings at pass ends: {ys[0]:.1f} -> {ys[-1]:.1f} MiB "
                f"(max {max(ys):.1f}), slope {slope:+.2f} MiB/h"
            )
    print(
        f"peak RSS (ru_maxrss): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} MiB"
    )
    if passes:
        rates = [p.rate for p in passes]
        print(
            f"throughput per pass: first {rates[0]:.0f}, last {rates[-1]:.0f}, median "
            f"{statistics.median(rates):.0f} msg/s; last/first {rates[-1] / rates[0]:.2f}"
        )
        cpu = [p.cpu_rate for p in passes]
        k = max(1, min(5, len(passes) // 4))
        head, tail = statistics.median(cpu[:k]), statistics.median(cpu[-k:])
        cpu_slope = (
            least_squares_slope([p.end_s for p in passes], [p.cpu_s for p in passes])
            if len(passes) >= 2
            else 0.0
        )
        print(
            f"CPU throughput per pass (messages per CPU second of this process): first "
            f"{cpu[0]:.0f}, last {cpu[-1]:.0f}, median {statistics.median(cpu):.0f}; median "
            f"of the last {k} / first {k} passes {tail / head:.2f}; CPU s per pass slope "
            f"{cpu_slope * 3600:+.2f} s/h"
        )
        span = passes[-1].end_s - passes[0].start_s
        print(
            f"machine during the soak: stolen {sum(p.steal_s for p in passes) / span:.2f} "
            f"cores, other processes {sum(p.others_s for p in passes) / span:.2f} cores, "
            f"this one {sum(p.cpu_s for p in passes) / span:.2f} cores (of {os.cpu_count()})"
        )
    wins = windows(passes, opts.window_min * 60.0)
    for lo, hi, rate in wins:
        inside = sorted(r / MIB for t, r in samples if lo <= t < hi)
        print(
            f"  window {lo / 60:5.1f}-{hi / 60:5.1f} min: {rate:6.0f} msg/s"
            + (
                f"  RSS samples median {inside[len(inside) // 2]:6.1f} max {inside[-1]:6.1f} MiB"
                if inside
                else ""
            )
        )
    if len(wins) >= 2:
        print(f"throughput last/first window: {wins[-1][2] / wins[0][2]:.2f}")
    counts = {(p.sent, p.suspends, p.dv_events) for p in passes}
    print(
        "every pass the same (messages, suspends, dV events): "
        + ("yes " + str(next(iter(counts))) if len(counts) == 1 else f"NO {sorted(counts)}")
    )
    bad = [p for p in passes if p.problems]
    print(f"passes with problems (unacknowledged messages, rejections): {len(bad)}")


if __name__ == "__main__":
    sys.exit(main())
