"""The real Cassini attitude records and kernels of ``../shared/data/cassini`` (SOURCES.md).

Read-only and absent in a fresh clone: ``../shared/data`` beside the repository, or the
directory ``GNC_REPLAY_SHARED_DATA`` names (as ``test/io/rawbag.py``); tests skip without.
"""

from __future__ import annotations

import csv
import gzip
import os
from pathlib import Path

import numpy as np
import pytest

CASSINI = (
    Path(
        os.environ.get("GNC_REPLAY_SHARED_DATA")
        or Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    )
    / "cassini"
).resolve()  # no "..": a text kernel line holds at most 132 characters
KERNELS = CASSINI / "kernels"
CK = KERNELS / "13056_13057ra.bc"
RECORDS = CASSINI / "records" / "13056_13057ra_raw.csv.gz"


def require() -> None:
    """Skip the calling test, saying why, when the Cassini data is not there."""
    if not (CK.is_file() and RECORDS.is_file()):
        pytest.skip(f"real Cassini data not found in {CASSINI} (set GNC_REPLAY_SHARED_DATA)")


def records() -> dict[str, np.ndarray]:
    """The CK's records as the CSV holds them: ``t_utc_iso`` (str), ``t_et``, ``sclk_ticks``,
    ``q`` (N, 4) x y z w as stored, ``rate`` (N, 3) body rad/s."""
    require()
    with gzip.open(RECORDS, "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    num = {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "t_utc_iso"}
    return {
        "t_utc_iso": np.array([r["t_utc_iso"] for r in rows]),
        "t_et": num["t_et"],
        "sclk_ticks": num["sclk_ticks"],
        "q": np.column_stack([num["qx"], num["qy"], num["qz"], num["qw"]]),
        "rate": np.column_stack([num["wx"], num["wy"], num["wz"]]),
    }
