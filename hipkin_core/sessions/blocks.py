"""Block checksums of a session CSV: the sha256 of every ``block_rows`` data rows, so that complete
rows stay protected when a file is cut short (a kill, a power cut, an interrupted copy).

The sidecar records ``block_rows`` and ``block_sha256``: the digest of the bytes of data rows
``[k·block_rows, (k+1)·block_rows)`` (each row with its end of line; the header line is not part of a
block: it is checked against the sidecar's columns). A closed session also records its last, partial
block. :func:`verify_blocks` checks every block whose rows are all present and says which rows no
checksum covers.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hipkin_core.errors import ValidationError

#: Rows per checksummed block written by default (10 s at 50 Hz).
BLOCK_ROWS = 500


def block_digests(rows: list[bytes] | tuple[bytes, ...], block_rows: int) -> list[str]:
    """The sha256 hex digests of consecutive blocks of ``rows`` (encoded lines with their end of line)."""
    return [hashlib.sha256(b"".join(rows[i : i + block_rows])).hexdigest() for i in range(0, len(rows), block_rows)]


def last_block_cut_digest(rows: list[bytes] | tuple[bytes, ...], block_rows: int) -> str | None:
    """The digest of the last block of ``rows`` without its last row (None without rows): what lets the
    rows before a cut last line be checked too."""
    if not rows:
        return None
    start = (len(rows) - 1) // block_rows * block_rows
    return hashlib.sha256(b"".join(rows[start:-1])).hexdigest()


def line_ends(data: bytes) -> np.ndarray:
    """Offsets of every ``\\n`` in ``data``."""
    return np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == 10)


@dataclass(frozen=True)
class BlockCheck:
    """What :func:`verify_blocks` found."""

    verified_rows: int  # rows 0 .. verified_rows - 1 match their block checksums
    missing_rows: int  # rows that the checksums cover but the file no longer holds


def verify_blocks(
    data: bytes,
    ends: np.ndarray,
    complete_rows: int,
    block_rows: int,
    digests: tuple[str, ...],
    *,
    total_rows: int | None,
    csv_path: Path,
    json_path: Path,
    last_block_cut: str | None = None,
) -> BlockCheck:
    """Check the recorded block digests against the complete rows of ``data``.

    ``ends`` are the offsets of the line ends (the first one ends the header); ``total_rows`` is the
    row count of a closed session (its last block may be short), None while it was being written.
    Raises naming the lines of the first block whose bytes changed."""
    covered = len(digests) * block_rows if total_rows is None else total_rows
    verified = 0
    for k, digest in enumerate(digests):
        start_row = k * block_rows
        stop_row = start_row + block_rows if total_rows is None else min(start_row + block_rows, total_rows)
        if stop_row > complete_rows or stop_row <= start_row:
            break
        found = hashlib.sha256(data[int(ends[start_row]) + 1 : int(ends[stop_row]) + 1]).hexdigest()
        if found != digest:
            raise ValidationError(
                f"{csv_path}: lines {start_row + 2}-{stop_row + 1} (block {k + 1}, {block_rows} rows a block): sha256 "
                f"{found} does not match {digest} recorded in {json_path}; the CSV changed after it was written"
            )
        verified = stop_row
    if last_block_cut is not None and total_rows is not None and complete_rows == total_rows - 1 > 0:
        start_row = (total_rows - 1) // block_rows * block_rows
        if verified == start_row:
            found = hashlib.sha256(data[int(ends[start_row]) + 1 : int(ends[complete_rows]) + 1]).hexdigest()
            if found != last_block_cut:
                raise ValidationError(
                    f"{csv_path}: lines {start_row + 2}-{complete_rows + 1} (the last block before the cut line): "
                    f"sha256 {found} does not match {last_block_cut} recorded in {json_path}; the CSV changed after "
                    f"it was written"
                )
            verified = complete_rows
    return BlockCheck(verified, max(0, covered - complete_rows))


__all__ = ["BLOCK_ROWS", "BlockCheck", "block_digests", "last_block_cut_digest", "line_ends", "verify_blocks"]
