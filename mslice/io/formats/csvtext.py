"""Text rows formatted by numpy (CSV rows, G-code lines, JSON numbers): the same bytes as
``"%.Nf" % round(value, N)`` and ``"%d"``, millions of rows a second, so that writing a long schedule does not
cost more than planning it."""

from __future__ import annotations

from typing import BinaryIO, Callable, Sequence

import numpy as np

from ...pool import write_in_order

EXACT = 2.0**52
"""Scaled values below this are whole numbers exactly in a double; a column with larger ones is formatted by
Python instead."""

QUADS = np.array([b"%04d" % k for k in range(10_000)]).view(np.uint32).ravel()
"""The four digits of every number below 10,000, as the uint32 their bytes make: text is made four digits at a
time."""

QUAD_DIGITS = np.array([len(str(k)) for k in range(10_000)])
"""How many digits each number below 10,000 has."""

KEEP = np.array([int.from_bytes(bytes(4 - c) + b"\xff" * c, "little") for c in range(5)], dtype=np.uint32)
"""Masks keeping the last c bytes of a four-digit group (the others become padding)."""


def fixed(values: np.ndarray, digits: int) -> np.ndarray:
    """Each value rounded to ``digits`` decimals (``digits`` 0: a whole number, no point) as a text cell, NaN as an
    empty one: rows of ASCII bytes with zero bytes padding them (a row's text is its bytes that are not zero), the
    last ``digits`` of them the decimals."""
    rounded = np.round(np.asarray(values, dtype=float), digits) + 0.0
    blank = np.isnan(rounded)
    scaled = np.where(blank, 0.0, rounded) * 10.0**digits
    if np.any(np.abs(scaled) >= EXACT):
        return _by_python(rounded, digits)
    whole = np.rint(scaled).astype(np.int64)
    integer, fraction = _divmod(np.abs(whole), 10**digits)
    negative = np.flatnonzero(whole < 0)
    quads = 1
    while np.any(integer >= 10 ** (4 * quads)):
        quads += 1
    # The text is made of four-byte words, written a column at a time: a minus sign's (only where some negative
    # number fills every group of the whole part), the whole part's, four digits each from the right, with leading
    # zeros made padding (but one digit always), and the point's and decimals'.
    sign = int(np.any(integer[negative] >= 10 ** (4 * quads - 1)))
    tail = (digits + 4) // 4 if digits else 0
    words = np.zeros((len(whole), sign + quads + tail), dtype=np.uint32)
    shown, seen = np.zeros(len(whole), dtype=np.int64), np.zeros(len(whole), dtype=bool)
    for q, value in enumerate(_groups_of_four(integer, quads)):
        count = np.where(seen, 4, QUAD_DIGITS[value] if q == quads - 1 else np.where(value > 0, QUAD_DIGITS[value], 0))
        words[:, sign + q] = QUADS[value] & KEEP[count]
        shown += count
        seen |= value > 0
    if digits:
        groups = _groups_of_four(fraction, tail)
        point = 4 * tail - digits - 1
        words[:, sign + quads] = (QUADS[groups[0]] & KEEP[3 - point]) | np.uint32(ord(".") << (8 * point))
        for q, group in enumerate(groups[1:], start=sign + quads + 1):
            words[:, q] = QUADS[group]
    text = words.view(np.uint8)
    text[negative, 4 * (sign + quads) - 1 - shown[negative]] = ord("-")
    if blank.any():
        text[blank] = 0
    return text


def shortest(values: np.ndarray, digits: int) -> np.ndarray:
    """Like :func:`fixed` with the fraction's trailing zeros dropped, one digit always kept: ``repr`` of the rounded
    value for 1e-4 <= |value| < 1e16 (and for zero), as JSON writes it, and the same number everywhere."""
    text = fixed(values, digits)
    fraction = text[:, text.shape[1] - digits:]
    trailing = np.cumprod(fraction[:, ::-1] == ord("0"), axis=1, dtype=bool)[:, ::-1]
    trailing[:, 0] = False
    fraction[trailing] = 0
    return text


def _groups_of_four(numbers: np.ndarray, count: int) -> list[np.ndarray]:
    """The ``count`` lowest groups of four decimal digits of each number, the most significant first."""
    groups = []
    for _ in range(count):
        numbers, group = _divmod(numbers, 10_000)
        groups.insert(0, group)
    return groups


def _divmod(numbers: np.ndarray, divisor: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.divmod`` of non-negative integers by a constant, in two thirds less time: numpy divides integers by a
    scalar fast (libdivide), but not in ``divmod``."""
    quotient = numbers // divisor
    return quotient, numbers - quotient * divisor


def labelled(codes: np.ndarray, labels: Sequence[str]) -> np.ndarray:
    """Each code's label as a text cell (zero bytes padding it)."""
    table = np.array([label.encode("ascii") for label in labels], dtype=bytes)
    return table[np.asarray(codes)].view(np.uint8).reshape(len(codes), -1)


def _by_python(rounded: np.ndarray, digits: int) -> np.ndarray:
    texts = [b"" if value != value else b"%.*f" % (digits, value) for value in rounded.tolist()]
    return np.array(texts, dtype=bytes).view(np.uint8).reshape(len(texts), -1)


def rows_text(parts: Sequence[np.ndarray | bytes]) -> bytes:
    """Rows made of text cells (arrays, a row each) and the text between them (bytes, the same in every row), one
    row after the other."""
    table = _table(parts)
    return table[table != 0].tobytes()


def row_groups(parts: Sequence[np.ndarray | bytes], sizes: Sequence[int]) -> list[bytes]:
    """The text of :func:`rows_text` cut into groups of ``sizes`` rows each (their sum: every row): one numpy pass
    for many short runs of rows, such as the points of every loop of a part."""
    table = _table(parts)
    widths = np.count_nonzero(table, axis=1)
    text = table[table != 0].tobytes()
    ends = np.concatenate([[0], np.cumsum(widths)])[np.cumsum(sizes, dtype=np.int64)].tolist()
    return [text[a:b] for a, b in zip([0] + ends[:-1], ends)]


def _table(parts: Sequence[np.ndarray | bytes]) -> np.ndarray:
    rows = next(len(part) for part in parts if isinstance(part, np.ndarray))
    columns = [part if isinstance(part, np.ndarray) else np.tile(np.frombuffer(part, dtype=np.uint8), (rows, 1))
               for part in parts]
    return np.concatenate(columns, axis=1)


def csv_text(cells: Sequence[np.ndarray]) -> bytes:
    """Rows of the given text cells (one array per column), comma-separated, each ending in a newline."""
    parts: list[np.ndarray | bytes] = []
    for cell in cells:
        parts += [cell, b","]
    parts[-1] = b"\n"
    return rows_text(parts)


def csv_writer(header: Sequence[str], rows: int, block_cells: Callable[[slice], Sequence[np.ndarray]],
               jobs: int = 1, block: int = 65536) -> Callable[[BinaryIO], None]:
    """A writer of a header row and ``rows`` rows, formatted ``block`` at a time by ``block_cells(rows)`` on up to
    ``jobs`` processes, written in order as they come: the text of millions of rows never sits in memory at once,
    and is the same on any number of processes."""

    def write(out: BinaryIO) -> None:
        out.write((",".join(header) + "\n").encode("ascii"))
        blocks = [slice(start, min(start + block, rows)) for start in range(0, rows, block)]
        write_in_order(lambda part: csv_text(block_cells(part)), blocks, out, jobs)

    return write
