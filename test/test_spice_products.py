"""SPICE products a navigation user can load (issue 22 items 6-9).

Unit tests of the ids, the meta-kernel and the comment areas, and the test a user would
run: the real Cassini kernels (cas00172.tsc, cas_v43.tf, naif0012.tls) furnished with the
run's meta-kernel, every CSV sample read back with ckgp/ckgpav, and no keyword of the run's
kernels assigned by the real set too.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import spiceypy as sp

from gnc_replay.core import frames
from gnc_replay.io import ck, history, spice_set
from gnc_replay.io.bag import Bag

sys.path.insert(0, str(Path(__file__).resolve().parent / "sim"))
import cassini_data

TOP = Path(__file__).resolve().parents[1]
T0_NS = 1_500_000_000 * 10**9
_ASSIGN = re.compile(r"^\s*([^\s=+]+)\s*\+?=", re.M)


def assignments(kernel: Path) -> dict[str, str]:
    """Keyword → assigned text of a text kernel's ``\\begindata`` blocks."""
    text = kernel.read_text(errors="replace")
    data = []
    on = False
    for line in text.splitlines():
        if line.strip().startswith("\\begindata"):
            on = True
        elif line.strip().startswith("\\begintext"):
            on = False
        elif on:
            data.append(line)
    block = "\n".join(data)
    out: dict[str, str] = {}
    matches = list(_ASSIGN.finditer(block))
    for m, nxt in zip(matches, [*matches[1:], None], strict=True):
        out[m.group(1)] = " ".join(block[m.end() : nxt.start() if nxt else None].split())
    return out


def _meta_kernel_files(tm: Path) -> list[Path]:
    a = assignments(tm)
    values = re.findall(r"'([^']*)'", a["PATH_VALUES"].replace("+' '", ""))
    symbols = re.findall(r"'([^']*)'", a["PATH_SYMBOLS"])
    files = re.findall(r"'([^']*)'", a["KERNELS_TO_LOAD"].replace("+' '", ""))
    out = []
    for name in files:
        path = name
        for s, v in zip(symbols, values, strict=True):
            path = path.replace(f"${s}", v)
        out.append(Path(path))
    return out


def _read_back(tm: Path, real: list[Path], csv_path: Path, clock: spice_set.DataClock) -> None:
    """ckgp and ckgpav at every sample of ``csv_path``, within 1 µrad of it."""
    t, q, _sigma = ck.read_csv(csv_path)
    loaded = [*map(str, real), str(tm)]
    with ck.furnished():
        for k in loaded:
            sp.furnsh(k)
        try:
            et = ck.utc_ns_to_et(t)
            worst = 0.0
            for e, qi in zip(et, q, strict=True):
                ticks = sp.sce2c(clock.sclk_id, float(e))
                c, _clk = sp.ckgp(clock.frame_id, ticks, 0, "J2000")
                c2, av, _clk2 = sp.ckgpav(clock.frame_id, ticks, 0, "J2000")
                assert np.all(np.isfinite(av))
                for cm in (c, c2):
                    rot = np.asarray(cm) @ frames.to_matrix(qi).T
                    angle = np.arccos(np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0))
                    worst = max(worst, float(angle))
            assert worst <= 1e-6, (csv_path.name, worst)
        finally:
            for k in reversed(loaded):
                sp.unload(k)


def _no_shared_keyword(tm: Path, real: list[Path]) -> None:
    """No text kernel the run's meta-kernel loads (its own or the real ones) assigns a
    keyword the real set assigns, except the leap-second table, which must be the same."""
    real_keys: dict[str, str] = {}
    for k in real:
        real_keys.update(assignments(k))
    real_resolved = {p.resolve() for p in real}
    for kernel in _meta_kernel_files(tm):
        if kernel.suffix == ".bc" or kernel.resolve() in real_resolved:
            continue
        shared = set(assignments(kernel)) & set(real_keys)
        lsk = {k for k in shared if k.startswith("DELTET/")}
        assert shared == lsk, (kernel.name, sorted(shared - lsk))
        for k in lsk:
            assert assignments(kernel)[k] == real_keys[k], k


# ------------------------------------------------------------------ unit tests
def test_simulated_ids_are_no_missions_and_cassinis_are_left_alone(tmp_path: Path) -> None:
    assert spice_set.SIM_SPACECRAFT_ID < -999_999  # below every spacecraft/instrument code
    assert spice_set.SIM_FRAME_ID == spice_set.SIM_SPACECRAFT_ID * 1000 >= -(2**31)
    keys = assignments(_write(tmp_path / "sclk", spice_set.sclk_kernel_text()))
    keys |= assignments(_write(tmp_path / "fk", spice_set.frame_kernel_text()))
    cassini = re.compile(r"(_-82\d{3}_|_-82\d{3}$|_82$|CASSINI)")
    assert not [k for k in keys if cassini.search(k)]
    assert "SCLK_DATA_TYPE_1000082" in keys and "NAIF_BODY_NAME" not in keys
    clock, note = spice_set.resolve_clock([], 0, [])
    assert clock == spice_set.SIMULATED and note == ""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_meta_kernel_loads_the_set_from_a_long_path(tmp_path: Path) -> None:
    deep = tmp_path.joinpath(*["a_rather_long_directory_name"] * 5) / "attitude"
    stamps = T0_NS + np.arange(0, 120, 2, dtype=np.int64) * 10**9
    q = frames.integrate(np.array([0.0, 0.0, 0.0, 1.0]), np.tile([0.0, 0.0, 2e-3 * 2], (60, 1)))
    report = {"suspend_id": "unended-1", "suspend_ended": False, "method": "scale_factor_drift"}
    written = ck.write_products(deep, "unended-1", stamps, q[:60], np.zeros((60, 3)), report)
    tm = spice_set.write_meta_kernel(deep, spice_set.SIMULATED)
    assert len(str(deep)) > 132 and max(map(len, tm.read_text().splitlines())) <= 80
    assert [p.name for p in _meta_kernel_files(tm)] == [
        "naif0012.tls",
        "gnc_replay_sim.tsc",
        "gnc_replay_sim.tf",
        "unended-1.bc",
    ]
    assert sorted(p.name for p in deep.iterdir() if p.suffix in (".tsc", ".tf")) == [
        "gnc_replay_sim.tf",
        "gnc_replay_sim.tsc",
    ]
    _read_back(tm, [], written.csv, spice_set.SIMULATED)  # type: ignore[arg-type]
    handle = sp.dafopr(str(written.ck))
    try:
        comments = "\n".join(sp.dafec(handle, 200, 1000)[1])
    finally:
        sp.dafcls(handle)
    for needed in ("producer: gnc_replay", "method: scale_factor_drift", "PRIOR ONLY", "PARTIAL"):
        assert needed in comments, needed


def test_history_pieces_are_labelled_and_leave_the_suspend_to_its_correction() -> None:
    log = history.AttitudeLog()
    for i in range(10):
        log.add(T0_NS + i * 10**9, [0, 0, 0, 1.0], [1e-5] * 3, aided=i not in (4, 5))
    cor = history.Corrected(
        "rev1",
        T0_NS + np.array([3, 4, 5, 6]) * 10**9,
        np.tile([0, 0, 0, 1.0], (4, 1)),
        np.zeros((4, 3)),
    )
    parts = history.pieces(log, history.EKF, [cor])
    assert [(p.label, p.stamp_ns.size) for p in parts] == [
        ("EKF STAR-AIDED", 3),
        ("CORRECTED rev1", 4),
        ("EKF STAR-AIDED", 3),
    ]


def test_history_sigma_of_the_variances_is_the_root_of_their_nonnegative_part() -> None:
    """An estimate recorded with its variances gets √max(v, 0) (NaN kept), as one with its
    1σ given keeps it, in recording order."""
    log = history.AttitudeLog()
    log.add_variances(T0_NS, [0, 0, 0, 1.0], np.array([4e-6, -1e-9, np.nan]))
    log.add(T0_NS + 10**9, [0, 0, 0, 1.0], [1e-5] * 3)
    log.add(T0_NS + 2 * 10**9, [0, 0, 0, 1.0])
    log.add_variances(T0_NS + 3 * 10**9, [0, 0, 0, 1.0], np.array([1e-10, 0.0, 9.0]))
    sigma = log.arrays()[2]
    np.testing.assert_array_equal(
        sigma,
        [
            [math.sqrt(4e-6), 0.0, np.nan],
            [1e-5] * 3,
            [np.nan] * 3,
            [math.sqrt(1e-10), 0.0, 3.0],
        ],
    )


# ------------------------------------------------------------------ beside the real kernels
@pytest.fixture(scope="module")
def real_set() -> list[Path]:
    cassini_data.require()
    k = cassini_data.KERNELS
    return [k / "naif0012.tls", k / "cas00172.tsc", k / "cas_v43.tf"]


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shortest shipped bag replayed through the graph: its attitude/ directory."""
    bag = TOP / "bags" / "rev283_group_d"
    if not bag.is_dir():
        pytest.skip(f"no shipped bag {bag} (run 'make bags')")
    out = tmp_path_factory.mktemp("sim_run")
    env = dict(os.environ, PYTHONPATH=str(TOP / "src"), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(bag), "-o", str(out), "--no-plots"]
    done = subprocess.run(cmd, check=False, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return out / "rev283_group_d" / "attitude"


def test_simulated_run_reads_back_beside_the_real_cassini_kernels(
    real_set: list[Path], simulated_run: Path
) -> None:
    tm = simulated_run / spice_set.META_KERNEL
    assert sorted(p.name for p in simulated_run.glob("*.t[sf]*")) == [
        "gnc_replay_sim.tf",
        "gnc_replay_sim.tsc",
    ]
    _no_shared_keyword(tm, real_set)
    for csv_path in sorted(simulated_run.glob("*.csv")):
        _read_back(tm, real_set, csv_path, spice_set.SIMULATED)
    segs = [
        s["segment_id"]
        for s in json.loads((simulated_run / "history.json").read_text())["segments"]
    ]
    assert segs == ["EKF STAR-AIDED", "CORRECTED rev283", "EKF STAR-AIDED"]


@pytest.fixture(scope="module")
def imported(real_set: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``gnc-replay import-ck`` of a 30-minute window of the real CK (written with its own
    records, ticks and rates): the bag."""
    from gnc_replay.cli import main
    from gnc_replay.sim import ckimport

    tmp = tmp_path_factory.mktemp("window")
    segs, _ = ckimport.read_segments(cassini_data.CK)
    seg = segs[0]
    n0 = 2000
    sel = slice(n0, n0 + 450)
    window = tmp / "window.bc"
    with ck.furnished(*real_set):
        handle = sp.ckopn(str(window), "window", 0)
        rate = seg.rate[sel] if seg.rate is not None else np.zeros((450, 3))
        ticks = seg.ticks[sel]
        sp.ckw03(
            handle,
            ticks[0],
            ticks[-1],
            seg.instrument,
            "J2000",
            True,
            seg.name,
            450,
            ticks,
            seg.quaternion[sel],
            rate,
            1,
            ticks[:1],
        )
        sp.ckcls(handle)
    bag = tmp / "bag"
    assert main(["import-ck", str(window), "--kernels", *map(str, real_set), "-o", str(bag)]) == 0
    return bag


def test_imported_data_is_written_on_cassinis_clock_redefining_nothing(
    real_set: list[Path], imported: Path, tmp_path: Path
) -> None:
    clock, note = spice_set.resolve_clock([], 0, [imported])
    assert note == "" and not clock.simulated
    assert (clock.sclk_id, clock.frame_id, clock.frame_name) == (-82, -82000, "CASSINI_SC_COORD")
    from gnc_replay import report

    stamps, quats = report.read_onboard(imported)
    log = history.AttitudeLog()
    for t, q in zip(stamps, quats, strict=True):
        log.add(int(t), q / np.linalg.norm(q))
    out = tmp_path / "attitude"
    parts = history.pieces(log, history.ONBOARD, [])
    history.write_history(out, parts, clock, [spice_set.SourceBag("bag", "x")])
    tm = spice_set.write_meta_kernel(out, clock)
    assert not list(out.glob("*.tsc")) and not list(out.glob("*.tf"))
    _no_shared_keyword(tm, real_set)
    _read_back(tm, real_set, out / "history.csv", clock)
    # the CK itself holds Cassini's frame and clock: the real kernels alone read it
    with ck.furnished(*real_set, out / "history.bc"):
        et = ck.utc_ns_to_et(stamps[:1])[0]
        c = sp.pxform("J2000", "CASSINI_SC_COORD", float(et))
        assert np.allclose(c, frames.to_matrix(quats[0] / np.linalg.norm(quats[0])), atol=1e-6)
    assert Bag.open(imported).info.custom_data


def test_refit_versions_load_after_their_first_and_replace_it_in_the_summary() -> None:
    from gnc_replay.report import _newest_versions

    assert spice_set.version_of("rev282.v12") == ("rev282", 12)
    assert spice_set.version_of("rev282") == ("rev282", 1)
    assert spice_set.version_of("rev282.v1") == ("rev282.v1", 1)  # the first has no suffix
    names = ["rev282.v10.bc", "rev282_joint.bc", "history.bc", "rev282.v2.bc", "rev282.bc"]
    order = sorted((Path(n) for n in names), key=spice_set._ck_order)
    assert [p.name for p in order] == [
        "rev282.bc",
        "rev282.v2.bc",
        "rev282.v10.bc",
        "rev282_joint.bc",
        "history.bc",
    ]
    reports = [Path(n) for n in ("history.json", "rev282.json", "rev282.v2.json", "rev283.json")]
    assert [p.name for p in _newest_versions(reports)] == [
        "history.json",
        "rev282.v2.json",
        "rev283.json",
    ]
