"""rosbag2's compression modes, undone with bounded memory and disk.

* file mode: each storage file is one zstd stream (``x_0.db3.zstd``); :func:`open_file_copy`
  decompresses it into a private temporary directory (removed at exit) and the storage
  reader opens that copy;
* message mode: each message's data is one zstd frame; :func:`decompress_message` inflates
  it, at most to the size its frame header declares.

A storage format other than zstd, a corrupt stream or a frame that inflates past its bound
is reported and left out: never are compressed bytes handed on as CDR.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

from backports import zstd

from gnc_replay.io.bag.problems import Report

#: Suffix of a file-mode compressed storage file, by format.
SUFFIXES = {".zstd": "zstd"}

#: A message whose frame declares no size inflates to at most this (bytes).
MESSAGE_LIMIT = 256 * 2**20

#: A file-mode stream inflates to at most this many times its size, plus :data:`FILE_SLACK`.
FILE_RATIO = 1000
FILE_SLACK = 64 * 2**20

_BLOCK = 2**20


def storage_suffix(path: Path) -> str:
    """The storage suffix of a storage file name (``.db3`` of ``x_0.db3.zstd``)."""
    return Path(path.stem).suffix if path.suffix in SUFFIXES else path.suffix


def open_file_copy(path: Path, report: Report) -> Path | None:
    """Decompress a file-mode storage file into a temporary copy.

    Returns:
        The copy (same name without the compression suffix), or None (reported) when the
        stream is corrupt or inflates past ``FILE_RATIO * size + FILE_SLACK`` bytes.
    """
    tmp = Path(tempfile.mkdtemp(prefix="gnc_replay_zstd_"))
    atexit.register(shutil.rmtree, tmp, True)
    copy = tmp / path.stem
    limit = FILE_RATIO * path.stat().st_size + FILE_SLACK
    written = 0
    try:
        with path.open("rb") as raw, zstd.open(raw, "rb") as src, copy.open("wb") as dst:
            while block := src.read(_BLOCK):
                written += len(block)
                if written > limit:
                    report(f"zstd stream inflates past {limit} bytes; file left out", path.name)
                    return None
                dst.write(block)
    except (zstd.ZstdError, OSError, EOFError) as exc:
        report(f"cannot decompress zstd file ({exc}); file left out", path.name)
        return None
    return copy


def decompress_message(data: bytes) -> tuple[bytes | None, str]:
    """One message-mode zstd frame inflated, bounded by its declared size.

    Returns:
        ``(data, "")``, or ``(None, why)`` when the frame is corrupt, cut short or too large.
    """
    try:
        declared = zstd.get_frame_info(data).decompressed_size
    except zstd.ZstdError as exc:
        return None, f"not a zstd frame ({exc})"
    limit = declared if declared is not None and declared >= 0 else MESSAGE_LIMIT
    decompressor = zstd.ZstdDecompressor()
    try:
        out = decompressor.decompress(data, max_length=limit + 1)
    except zstd.ZstdError as exc:
        return None, f"corrupt zstd frame ({exc})"
    if len(out) > limit:
        return None, f"zstd frame inflates past {limit} bytes"
    if not decompressor.eof:
        return None, "zstd frame cut short"
    return out, ""
