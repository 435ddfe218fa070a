"""SPICE C-kernels (type 3) and the CSV/JSON products of the reacquisition correction.

Burk (2017) §VI: the corrected attitude of every Grand Finale suspend went to the
magnetometer team as C-kernels. This module writes, per suspend, into one directory:

* ``<id>.bc``: CK type 3 (``ckw03``) for spacecraft −82 (Cassini), CK frame −82000
  (``CASSINI_SC_COORD``), reference J2000, with angular velocity; a new interpolation
  interval wherever the samples have a gap.
* ``<id>.tsc``: the spacecraft clock kernel the CK's time tags need (see
  :func:`sclk_kernel_text`: a documented *linear* clock, not Cassini's real one).
* ``<id>.tf``: a frame kernel defining ``CASSINI_SC_COORD`` (−82000) as a CK frame.
* ``<id>.csv``: ``t,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z`` — t the bag time (UTC POSIX s,
  as stamped), the quaternion J2000 → body (Hamilton, scalar last, the project's
  convention), 1σ in rad per body axis.
* ``<id>.json``: the fit report.

The leap-second kernel ships with the package (``gnc_replay/data/naif0012.tls``).

Quaternions: the project's q is the SPICE C-matrix already (``v_body = R(q) v_J2000``,
R the Hamilton matrix), and SPICE quaternions are Hamilton scalar-first with
``q2m(q) = C``; so the SPICE quaternion is ``(w, x, y, z)``, reordered, *not* conjugated.
Angular velocity in a type 3 CK is the body's rate relative to the reference frame,
expressed in the reference frame: ``ω_J2000 = R(q)ᵀ ω_body``.
"""

from __future__ import annotations

import contextlib
import csv
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import spiceypy as sp
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.errors import InputError, OutputError
from gnc_replay.io.products import write_json

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

NS_PER_S = 1_000_000_000
SPACECRAFT_ID = -82
CK_FRAME_ID = -82000
CK_FRAME_NAME = "CASSINI_SC_COORD"
REFERENCE_FRAME = "J2000"
#: UTC POSIX time of J2000 (2000-01-01T12:00:00 UTC), s. SPICE's "UTC seconds past
#: J2000" count no leap seconds, exactly like POSIX time.
POSIX_J2000_S = 946_728_000
#: The linear SCLK's zero: 1958-01-01T00:00:00 TDB (Cassini's clock also counts from
#: 1958), as TDB seconds past J2000: −(15340.5 days).
SCLK_EPOCH_ET = -1_325_419_200.0
#: Fine ticks per second of the linear SCLK.
SCLK_TICKS_PER_S = 256
CSV_HEADER = ("t", "qx", "qy", "qz", "qw", "sigma_x", "sigma_y", "sigma_z")

_SPICE_LOCK = threading.RLock()


def leapseconds_kernel() -> Path:
    """Path of the shipped leap-second kernel (``gnc_replay/data/naif0012.tls``)."""
    return Path(str(resources.files("gnc_replay") / "data" / "naif0012.tls"))


@contextlib.contextmanager
def furnished(*kernels: Path) -> Iterator[None]:
    """Load kernels (always the shipped LSK first) for the block, then unload them.

    SPICE's kernel pool is process-global: a lock serializes blocks, and only the files
    loaded here are unloaded (others' kernels stay).
    """
    paths = [leapseconds_kernel(), *kernels]
    with _SPICE_LOCK:
        for p in paths:
            sp.furnsh(str(p))
        try:
            yield
        finally:
            for p in reversed(paths):
                sp.unload(str(p))


def utc_ns_to_et(stamp_ns: ArrayLike) -> Array:
    """UTC POSIX ns → ephemeris time (TDB s past J2000) with the loaded LSK.

    ET − UTC (leap seconds, 32.184 s, the 1.7 ms periodic term) comes from SPICE
    ``deltet``, evaluated on a 60 s grid and interpolated (error < 1e-13 s); a leap second
    inside the span falls back to one ``deltet`` per sample. Must run inside
    :func:`furnished`.
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    utc = (t - POSIX_J2000_S * NS_PER_S).astype(np.float64) / NS_PER_S
    if t.size == 0:
        return utc
    grid = np.arange(utc.min(), utc.max() + 60.0, 60.0)
    grid[-1] = max(grid[-1], utc.max())
    delta = np.array([sp.deltet(float(g), "UTC") for g in grid])
    if np.any(np.abs(np.diff(delta)) > 0.5):
        delta_all = np.array([sp.deltet(float(u), "UTC") for u in utc])
        return np.asarray(utc + delta_all, dtype=np.float64)
    return np.asarray(utc + np.interp(utc, grid, delta), dtype=np.float64)


def sclk_kernel_text() -> str:
    """Text of the linear SCLK kernel for spacecraft −82.

    A type 1 SCLK with one partition and one coefficient record: two fields (seconds
    modulo 2³², 1/256 s fine ticks), running at exactly one second per TDB second from
    1958-01-01T00:00:00 TDB. It is *not* Cassini's real clock correlation (that came
    from the flight SCLK kernels, cas00172.tsc …); it only has to map the CK's time
    tags to ET the same way when written and when read, which a linear clock does
    exactly. Use it with the CKs written here, not with flight CKs.
    """
    return f"""KPL/SCLK

Linear spacecraft clock for gnc_replay C-kernels (spacecraft -82, Cassini)
===========================================================================

Written by gnc_replay.io.ck. Encoded SCLK (ticks) = 256 * (ET - ET0) with
ET0 = 1958-01-01T00:00:00 TDB = {SCLK_EPOCH_ET:.1f} s past J2000 TDB.
Clock string: "SSSSSSSSSS.FFF" (seconds, 1/256 s fine ticks). The parallel time
system is TDB (SCLK01_TIME_SYSTEM = 1), so the mapping is exact and linear.
This is not the flight clock correlation of Cassini.

\\begindata

SCLK_KERNEL_ID           = ( @2017-01-01/00:00:00 )
SCLK_DATA_TYPE_82        = ( 1 )
SCLK01_TIME_SYSTEM_82    = ( 1 )
SCLK01_N_FIELDS_82       = ( 2 )
SCLK01_MODULI_82         = ( 4294967296 {SCLK_TICKS_PER_S} )
SCLK01_OFFSETS_82        = ( 0 0 )
SCLK01_OUTPUT_DELIM_82   = ( 1 )
SCLK_PARTITION_START_82  = ( 0.0000000000000E+00 )
SCLK_PARTITION_END_82    = ( 1.0995116277760E+12 )
SCLK01_COEFFICIENTS_82   = ( 0.0000000000000E+00  {SCLK_EPOCH_ET:.13E}  1.0000000000000E+00 )

\\begintext
"""


def frame_kernel_text() -> str:
    """Text of the frame kernel defining ``CASSINI_SC_COORD`` (−82000) as a CK frame."""
    return f"""KPL/FK

Cassini spacecraft frame for gnc_replay C-kernels
===========================================================================

Written by gnc_replay.io.ck. {CK_FRAME_NAME} ({CK_FRAME_ID}) is the spacecraft
body frame (+X SRU boresight, +Y magnetometer boom, -Z HGA), a CK frame (class 3)
whose orientation relative to J2000 comes from the CK beside this file, with
time tags in the SCLK of spacecraft {SPACECRAFT_ID}.

\\begindata

NAIF_BODY_NAME              += ( 'CASSINI' )
NAIF_BODY_CODE              += ( {SPACECRAFT_ID} )

FRAME_{CK_FRAME_NAME}     = {CK_FRAME_ID}
FRAME_{CK_FRAME_ID}_NAME        = '{CK_FRAME_NAME}'
FRAME_{CK_FRAME_ID}_CLASS       = 3
FRAME_{CK_FRAME_ID}_CLASS_ID    = {CK_FRAME_ID}
FRAME_{CK_FRAME_ID}_CENTER      = {SPACECRAFT_ID}
CK_{CK_FRAME_ID}_SCLK           = {SPACECRAFT_ID}
CK_{CK_FRAME_ID}_SPK            = {SPACECRAFT_ID}

\\begintext
"""


def body_rates(stamp_ns: ArrayLike, attitude: ArrayLike) -> Array:
    """Body rates (rad/s, body) implied by an attitude history, per sample.

    From the rotation between neighbouring samples (``q_{k+1} = q(−Δφ) ⊗ q_k``): the
    mean of the rates of the intervals on either side (one side at the ends).
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    q = frames.as_quat(attitude)
    if t.size < 2:
        return np.zeros((t.size, 3))
    dt = np.diff(t).astype(np.float64) / NS_PER_S
    dphi = -frames.to_rotvec(frames.multiply(q[1:], frames.conjugate(q[:-1])))
    w = dphi / dt[:, None]
    out = np.empty((t.size, 3))
    out[0] = w[0]
    out[-1] = w[-1]
    out[1:-1] = 0.5 * (w[1:] + w[:-1])
    return out


def interval_starts(stamp_ns: ArrayLike, gap_threshold: float | None = None) -> IntArray:
    """Indices of samples that start a new CK interpolation interval.

    Args:
        stamp_ns: (N,) sample times, ns.
        gap_threshold: s; a step longer than this starts a new interval. None: 4 × the
            median step.
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    if t.size < 2:
        return np.zeros(min(t.size, 1), dtype=np.int64)
    dt = np.diff(t).astype(np.float64) / NS_PER_S
    limit = 4.0 * float(np.median(dt)) if gap_threshold is None else float(gap_threshold)
    return np.concatenate(([0], np.flatnonzero(dt > limit) + 1)).astype(np.int64)


@dataclass(frozen=True)
class CkProducts:
    """Files written for one suspend (None when not written)."""

    ck: Path
    sclk: Path
    frame: Path
    csv: Path | None = None
    report: Path | None = None


def write_ck(
    directory: Path,
    name: str,
    stamp_ns: ArrayLike,
    attitude: ArrayLike,
    rates_body: ArrayLike | None = None,
    *,
    gap_threshold: float | None = None,
    segment_id: str | None = None,
) -> CkProducts:
    """Write ``<name>.bc`` (CK type 3) with its ``<name>.tsc`` and ``<name>.tf``.

    Args:
        directory: output directory (created).
        name: file stem, e.g. the suspend id.
        stamp_ns: (N,) increasing UTC POSIX ns.
        attitude: (N, 4) J2000 → body (x, y, z, w), the project's convention.
        rates_body: (N, 3) body rates, rad/s; None: derived from the attitude history.
        gap_threshold: s, see :func:`interval_starts`.
        segment_id: CK segment id (≤ 40 characters); default ``name``.

    Returns:
        The paths written.

    Raises:
        InputError: on fewer than 2 samples or non-increasing stamps.
        OutputError: when a file cannot be written.
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    q = frames.normalize(np.asarray(attitude, dtype=np.float64).reshape(-1, 4))
    if t.size < 2 or t.size != q.shape[0]:
        raise InputError(f"CK needs >= 2 samples with one attitude each ({name})")
    if np.any(np.diff(t) <= 0):
        raise InputError(f"CK stamps must increase strictly ({name})")
    w_body = body_rates(t, q) if rates_body is None else np.asarray(rates_body, dtype=float)
    w_j2000 = frames.rotate_to_j2000(q, w_body.reshape(-1, 3))
    spice_q = np.ascontiguousarray(q[:, [3, 0, 1, 2]])
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        sclk = directory / f"{name}.tsc"
        fk = directory / f"{name}.tf"
        ck = directory / f"{name}.bc"
        sclk.write_text(sclk_kernel_text())
        fk.write_text(frame_kernel_text())
        if ck.exists():
            ck.unlink()
    except OSError as exc:
        raise OutputError(f"cannot write kernels in {directory}: {exc}") from exc
    starts = interval_starts(t, gap_threshold)
    with furnished(sclk, fk):
        et = utc_ns_to_et(t)
        ticks = np.array([sp.sce2c(SPACECRAFT_ID, float(e)) for e in et])
        try:
            handle = sp.ckopn(str(ck), "gnc_replay corrected attitude", 0)
        except sp.utils.exceptions.SpiceyError as exc:
            raise OutputError(f"cannot create {ck}: {exc}") from exc
        try:
            sp.ckw03(
                handle,
                float(ticks[0]),
                float(ticks[-1]),
                CK_FRAME_ID,
                REFERENCE_FRAME,
                True,
                (segment_id or name)[:40],
                int(t.size),
                ticks,
                spice_q,
                np.ascontiguousarray(w_j2000),
                int(starts.size),
                ticks[starts],
            )
        finally:
            sp.ckcls(handle)
    return CkProducts(ck=ck, sclk=sclk, frame=fk)


def format_stamp(stamp_ns: int) -> str:
    """UTC POSIX ns → seconds with 9 decimals, exactly (no float rounding)."""
    sign = "-" if stamp_ns < 0 else ""
    sec, ns = divmod(abs(int(stamp_ns)), NS_PER_S)
    return f"{sign}{sec}.{ns:09d}"


def parse_stamp(text: str) -> int:
    """Inverse of :func:`format_stamp` (also accepts fewer decimals)."""
    text = text.strip()
    sign = -1 if text.startswith("-") else 1
    whole, _, frac = text.lstrip("+-").partition(".")
    return sign * (int(whole) * NS_PER_S + int((frac + "000000000")[:9] or 0))


def write_csv(path: Path, stamp_ns: ArrayLike, attitude: ArrayLike, sigma: ArrayLike) -> Path:
    """Write ``t,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z`` (see the module docstring).

    Raises:
        OutputError: when the file cannot be written.
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    q = np.asarray(attitude, dtype=np.float64).reshape(-1, 4)
    s = np.asarray(sigma, dtype=np.float64).reshape(-1, 3)
    if not (t.size == q.shape[0] == s.shape[0]):
        raise InputError(f"CSV columns differ in length ({path})")
    lines = [",".join(CSV_HEADER)]
    lines.extend(
        f"{format_stamp(int(ti))},{qi[0]:.17g},{qi[1]:.17g},{qi[2]:.17g},{qi[3]:.17g},"
        f"{si[0]:.6e},{si[1]:.6e},{si[2]:.6e}"
        for ti, qi, si in zip(t, q, s, strict=True)
    )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc}") from exc
    return path


def read_csv(path: Path) -> tuple[IntArray, Array, Array]:
    """Read a CSV written by :func:`write_csv`: (stamp_ns, attitude (N,4), sigma (N,3)).

    Raises:
        InputError: when the header or a row is malformed (names the line).
    """
    with Path(path).open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) != CSV_HEADER:
        raise InputError(f"{path}: header is not {','.join(CSV_HEADER)}")
    t = np.empty(len(rows) - 1, dtype=np.int64)
    vals = np.empty((len(rows) - 1, 7))
    for i, row in enumerate(rows[1:]):
        try:
            t[i] = parse_stamp(row[0])
            vals[i] = [float(v) for v in row[1:8]]
        except (ValueError, IndexError) as exc:
            raise InputError(f"bad row: {exc}", f"{path}:{i + 2}") from exc
    return t, vals[:, :4], vals[:, 4:]


def read_ck(
    products: CkProducts, stamp_ns: ArrayLike, tolerance_ticks: int = 0
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """C-matrix and angular velocity from a CK at UTC POSIX ns (``ckgpav``).

    Returns:
        (M, 3, 3) C-matrices (J2000 → body), (M, 3) angular velocity (J2000, rad/s) and an
        (M,) mask of times the CK covered (others are NaN).
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    cmat = np.full((t.size, 3, 3), np.nan)
    av = np.full((t.size, 3), np.nan)
    found = np.zeros(t.size, dtype=bool)
    with furnished(products.sclk, products.frame, products.ck):
        et = utc_ns_to_et(t)
        for i, e in enumerate(et):
            ticks = sp.sce2c(SPACECRAFT_ID, float(e))
            try:
                c, a, _clk = sp.ckgpav(CK_FRAME_ID, ticks, tolerance_ticks, REFERENCE_FRAME)
            except sp.utils.exceptions.NotFoundError:
                continue
            cmat[i], av[i], found[i] = c, a, True
    return cmat, av, found


def write_products(
    directory: Path,
    name: str,
    stamp_ns: ArrayLike,
    attitude: ArrayLike,
    sigma: ArrayLike,
    report: Mapping[str, Any],
    *,
    rates_body: ArrayLike | None = None,
    gap_threshold: float | None = None,
) -> CkProducts:
    """Write CK (+ SCLK, FK), CSV and JSON report of one suspend into ``directory``.

    The report gets a ``products`` entry naming the files and the kernel conventions.
    """
    kernels = write_ck(directory, name, stamp_ns, attitude, rates_body, gap_threshold=gap_threshold)
    csv_path = write_csv(Path(directory) / f"{name}.csv", stamp_ns, attitude, sigma)
    full = dict(report)
    full["products"] = {
        "ck": kernels.ck.name,
        "sclk": kernels.sclk.name,
        "frame_kernel": kernels.frame.name,
        "leapseconds": "gnc_replay/data/naif0012.tls",
        "csv": csv_path.name,
        "spacecraft": SPACECRAFT_ID,
        "ck_frame": CK_FRAME_ID,
        "reference": REFERENCE_FRAME,
        "quaternion": "CSV: x,y,z,w Hamilton J2000->body; CK: SPICE w,x,y,z (C-matrix)",
    }
    json_path = write_json(Path(directory) / f"{name}.json", full)
    return CkProducts(
        ck=kernels.ck, sclk=kernels.sclk, frame=kernels.frame, csv=csv_path, report=json_path
    )
