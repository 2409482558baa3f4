"""Writing files whole or not at all: into a hidden temporary beside the target, renamed into place at the end,
so that an error never leaves a partial file or job behind; and JSON as mslice writes it."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping

from ..errors import MsliceError

Content = "bytes | Callable[[BinaryIO], None]"
"""A file's content: bytes, or a function that writes it to a binary file (for schedules too large to hold as one
string)."""


def dumps_json(data: Any) -> bytes:
    """Stable, readable JSON: sorted keys, fixed indentation, trailing newline."""
    return (json.dumps(data, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


def write_job_dir(target: Path, files: Mapping[str, "bytes | Callable[[BinaryIO], None]"]) -> None:
    """Replace ``target`` with a directory holding exactly ``files``, atomically.

    A file's content is bytes, or a function that writes it to a binary file
    (for schedules too large to hold as one string).

    An existing ``target`` is replaced only if it is an mslice job directory
    (it holds a ``job.json``); anything else is refused, never deleted.
    """
    target = Path(target)
    if target.exists() and not (target / "job.json").is_file():
        raise MsliceError(f"{target}: exists and is not an mslice job directory; refusing to replace it")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise MsliceError(f"{target}: cannot create the job directory: {exc.strerror}") from None
    retired = None
    try:
        for name, data in files.items():
            with open(staging / name, "wb") as out:
                if callable(data):
                    data(out)
                else:
                    out.write(data)
        os.chmod(staging, 0o755)
        if target.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
            os.rmdir(retired)
            target.rename(retired)
        staging.rename(target)
    except BaseException as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if retired is not None and retired.exists() and not target.exists():
            retired.rename(target)
        if isinstance(exc, OSError):
            raise MsliceError(f"{target}: cannot write the job directory: {exc.strerror}") from None
        raise
    if retired is not None:
        shutil.rmtree(retired, ignore_errors=True)


def write_file(path: Path, data: "bytes | Callable[[BinaryIO], None]") -> None:
    """Write one file whole or not at all: into a temporary file beside it, then renamed.

    ``data`` is the content, or a function that writes it to a binary file.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(handle, "wb") as out:
            if callable(data):
                data(out)
            else:
                out.write(data)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException as exc:
        if "temporary" in locals() and os.path.exists(temporary):
            os.unlink(temporary)
        if isinstance(exc, OSError):
            raise MsliceError(f"{path}: cannot write: {exc.strerror}") from None
        raise

