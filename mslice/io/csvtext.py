"""CSV rows formatted by numpy: the same bytes as ``"%.Nf" % round(value, N)`` and ``"%d"``, millions of rows a
second, so that writing a long schedule does not cost more than planning it."""

from __future__ import annotations

from typing import BinaryIO, Callable, Sequence

import numpy as np

EXACT = 2.0**52
"""Scaled values below this are whole numbers exactly in a double; a column with larger ones is formatted by
Python instead."""

POWERS = 10 ** np.arange(19, dtype=np.int64)

QUADS = np.array([b"%04d" % k for k in range(10_000)]).view(np.uint8).reshape(10_000, 4)
"""The four digits of every number below 10,000: the text of a number is looked up four digits at a time."""


def fixed(values: np.ndarray, digits: int) -> np.ndarray:
    """Each value rounded to ``digits`` decimals (``digits`` 0: a whole number, no point) as a text cell, NaN as an
    empty one: rows of ASCII bytes right-aligned, zero bytes padding them on the left."""
    rounded = np.round(np.asarray(values, dtype=float), digits) + 0.0
    blank = np.isnan(rounded)
    scaled = np.where(blank, 0.0, rounded) * 10.0**digits
    if np.any(np.abs(scaled) >= EXACT):
        return _by_python(rounded, digits)
    whole = np.rint(scaled).astype(np.int64)
    size = np.abs(whole)
    # Digits each row shows: all of its number, and at least one before the point.
    shown = np.maximum(np.searchsorted(POWERS, size, side="right"), digits + 1)
    quads = -(-(int(shown.max(initial=1)) + 1) // 4)
    width = 4 * quads
    text = np.concatenate([QUADS[(size // POWERS[4 * q]) % 10_000] for q in range(quads - 1, -1, -1)], axis=1)
    text[np.arange(width)[None, :] < (width - shown)[:, None]] = 0
    negative = np.flatnonzero(whole < 0)
    text[negative, width - 1 - shown[negative]] = ord("-")
    text[blank] = 0
    if not digits:
        return text
    point = np.full((len(text), 1), ord("."), dtype=np.uint8)
    point[blank] = 0
    return np.concatenate([text[:, :width - digits], point, text[:, width - digits:]], axis=1)


def labelled(codes: np.ndarray, labels: Sequence[str]) -> np.ndarray:
    """Each code's label as a text cell (zero bytes padding it)."""
    table = np.array([label.encode("ascii") for label in labels], dtype=bytes)
    return table[np.asarray(codes)].view(np.uint8).reshape(len(codes), -1)


def _by_python(rounded: np.ndarray, digits: int) -> np.ndarray:
    texts = [b"" if value != value else b"%.*f" % (digits, value) for value in rounded.tolist()]
    return np.array(texts, dtype=bytes).view(np.uint8).reshape(len(texts), -1)


def csv_text(cells: Sequence[np.ndarray]) -> bytes:
    """Rows of the given text cells (one array per column), comma-separated, each ending in a newline."""
    rows = len(cells[0])
    comma = np.full((rows, 1), ord(","), dtype=np.uint8)
    parts = []
    for cell in cells:
        parts += [cell, comma]
    parts[-1] = np.full((rows, 1), ord("\n"), dtype=np.uint8)
    table = np.concatenate(parts, axis=1).reshape(-1)
    return table[table != 0].tobytes()


def csv_writer(header: Sequence[str], rows: int, block_cells: Callable[[slice], Sequence[np.ndarray]],
               block: int = 65536) -> Callable[[BinaryIO], None]:
    """A writer of a header row and ``rows`` rows, formatted ``block`` at a time by ``block_cells(rows)`` so that
    the text of millions of rows never sits in memory at once."""

    def write(out: BinaryIO) -> None:
        out.write((",".join(header) + "\n").encode("ascii"))
        for start in range(0, rows, block):
            out.write(csv_text(block_cells(slice(start, min(start + block, rows)))))

    return write
