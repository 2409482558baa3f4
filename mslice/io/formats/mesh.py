"""Read mesh files (STL, OBJ, PLY, 3MF) into plain triangle arrays.

This is the input half of the I/O layer: it reads bytes and parses them, and
says clearly when a file is not what it claims to be. Repairs and checks of
the geometry belong to :mod:`mslice.slicing.mesh`.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from ...errors import MsliceError
from ...slicing.mesh import MeshData

FORMATS = {".stl": "stl", ".obj": "obj", ".ply": "ply", ".3mf": "3mf"}

_STL_RECORD = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attributes", "<u2")])


def read_mesh(path: str | Path) -> MeshData:
    """Read a mesh file; raise :class:`MsliceError` naming the problem (not the file)."""
    path = Path(path)
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise MsliceError(f"unknown mesh format '{path.suffix or '(none)'}' (mslice reads {', '.join(FORMATS)})")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MsliceError("no such file") from None
    except IsADirectoryError:
        raise MsliceError("is a directory, not a mesh file") from None
    except OSError as exc:
        raise MsliceError(f"cannot read: {exc.strerror}") from None
    if not data.strip():
        raise MsliceError("the file is empty")
    digest = hashlib.sha256(data).hexdigest()
    if kind == "stl" and _is_binary_stl(data):
        vertices, faces = _parse_binary_stl(data)
    else:
        vertices, faces = _parse_with_trimesh(data, kind)
    if len(faces) == 0:
        raise MsliceError("the file holds no triangles")
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise MsliceError(f"{bad} vertices have NaN or infinite coordinates")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MsliceError("faces refer to vertices the file does not have")
    return MeshData(vertices=vertices, faces=faces, sha256=digest)


def _is_binary_stl(data: bytes) -> bool:
    """Binary unless the file reads as ASCII STL ('solid' ... 'facet')."""
    if not data.lstrip().startswith(b"solid"):
        return True
    if len(data) >= 84 and 84 + 50 * int.from_bytes(data[80:84], "little") == len(data):
        return True
    head = data[:4096]
    try:
        head.decode("ascii")
    except UnicodeDecodeError:
        return True
    return b"facet" not in head and b"endsolid" not in data[-512:]


def _parse_binary_stl(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    if len(data) < 84:
        raise MsliceError(f"truncated binary STL: {len(data)} bytes, shorter than the 84-byte header")
    count = int.from_bytes(data[80:84], "little")
    body = len(data) - 84
    if body != 50 * count:
        held = body / 50
        raise MsliceError(
            f"binary STL header says {count} triangles but the file holds {held:g} "
            f"({len(data)} bytes; {84 + 50 * count} expected): truncated or corrupt"
        )
    records = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)
    corners = records["corners"].reshape(-1, 3)
    faces = np.arange(len(corners), dtype=np.int64).reshape(-1, 3)
    return corners, faces


def _parse_with_trimesh(data: bytes, kind: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for malformed files
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MsliceError(f"not a readable {kind.upper()} file: {reason}") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MsliceError(f"not a readable {kind.upper()} file: no triangle mesh in it")
    vertices = np.asarray(loaded.vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    return vertices, faces
