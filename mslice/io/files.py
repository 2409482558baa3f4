"""Writing files whole or not at all, JSON as mslice writes it, and reading a file of ours as input.

Every file is first written under a hidden temporary name beside its target
(``.NAME.XXXXXX.mslice-tmp``); only when all of a command's files are
written are they renamed into place, together, with SIGINT and SIGTERM held
off for those few renames. A full disk, a permission error, a signal or a
bug before that removes the temporaries and any folder made for them, so an
existing file or job is left as it was, byte for byte. Targets are resolved
first: a symbolic link is followed (its target is updated), and a job
directory that is the current directory works like any other.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Mapping, Union

from ..errors import MsliceError

Content = Union[bytes, Callable[[BinaryIO], None]]
"""A file's content: bytes, or a function that writes it to a binary file (for schedules too large to hold as one
string)."""

TEMPORARY = ".mslice-tmp"
"""What the names of files being written end with (a video's carries it before its own suffix)."""


def dumps_json(data: Any) -> bytes:
    """Stable, readable JSON: sorted keys, fixed indentation, trailing newline."""
    return (json.dumps(data, indent=1, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


def write_files(files: Mapping[Path, Content], remove: Iterable[Path] = ()) -> None:
    """Write every file of ``files`` whole, then put them in place together and delete ``remove``; or, on any
    failure, none of it (see the module). An OSError becomes :class:`MsliceError` naming the file."""
    targets = {_resolved(path): data for path, data in files.items()}
    created: list[Path] = []
    staged: list[tuple[Path, Path]] = []
    current = None
    try:
        for target, data in targets.items():
            current = target
            if target.is_dir():
                raise IsADirectoryError(21, "Is a directory", str(target))
            created += _make_folders(target.parent)
            staged.append((_stage(target, data), target))
        _commit(staged, [_resolved(path) for path in remove])
    except BaseException as exc:
        for temporary, _ in staged:
            _unlink(temporary)
        for folder in reversed(created):
            try:
                folder.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            where = exc.filename if exc.filename and TEMPORARY not in str(exc.filename) else current
            raise MsliceError(f"{where}: cannot write: {exc.strerror or exc}") from None
        raise


def write_file(path: Path, data: Content) -> None:
    """Write one file whole or not at all."""
    write_files({Path(path): data})


def write_job_dir(target: Path, files: Mapping[str, Content], replaced: Iterable[str] = ()) -> None:
    """Make ``target`` a job directory holding ``files`` (by name), all or nothing.

    ``replaced`` names earlier files of the job that the new ones supersede:
    they are removed once the new ones are in place. An existing ``target``
    must be an mslice job directory (it holds a ``job.json``) that may be
    written: anything else is refused, never changed.
    """
    target = _resolved(target)
    if target.exists():
        if not target.is_dir() or not (target / "job.json").is_file():
            raise MsliceError(f"{target}: exists and is not an mslice job directory; refusing to replace it")
        for path in (target, target / "job.json"):
            if not _writable(path):
                raise MsliceError(f"{path}: is read-only; refusing to change the job (make it writable first)")
    for name in list(files) + list(replaced):
        if not plain_name(name):
            raise MsliceError(f"{target}: '{name}' is not a plain file name; refusing to write outside the job")
    leftovers = [p for p in target.glob(f".*{TEMPORARY}*")] if target.is_dir() else []
    stale = [target / name for name in replaced if name not in files] + leftovers
    write_files({target / name: data for name, data in files.items()}, remove=stale)


def plain_name(name: object) -> bool:
    """Whether ``name`` is a file name that stays in its folder: no path, not hidden, not empty."""
    return isinstance(name, str) and bool(name) and "/" not in name and "\\" not in name and not name.startswith(".")


def _resolved(path: Path) -> Path:
    """The absolute path with every symbolic link followed (the file a link names is the one written)."""
    return Path(os.path.realpath(path))


def _writable(path: Path) -> bool:
    """Whether ``path`` may be written: its mode allows it (even for root) and the process may."""
    mode = path.stat().st_mode
    return bool(mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)) and os.access(path, os.W_OK)


def _make_folders(folder: Path) -> list[Path]:
    """Make ``folder`` and its missing parents; the ones made, outermost first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    made = []
    for path in reversed(missing):
        path.mkdir()
        made.append(path)
    return made


def _stage(target: Path, data: Content) -> Path:
    """``data`` written to a hidden temporary beside ``target``: its path."""
    handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=TEMPORARY, dir=target.parent)
    temporary = Path(name)
    try:
        with os.fdopen(handle, "wb") as out:
            if callable(data):
                data(out)
            else:
                out.write(data)
        os.chmod(temporary, 0o644)
    except BaseException:
        _unlink(temporary)
        raise
    return temporary


def _commit(staged: Iterable[tuple[Path, Path]], remove: Iterable[Path]) -> None:
    """Rename every temporary onto its target and delete ``remove``, with SIGINT and SIGTERM held until done."""
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        for temporary, target in staged:
            os.replace(temporary, target)
        for path in remove:
            try:
                _unlink(path)
            except OSError:
                pass
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def input_bytes(path: Path, what: str) -> bytes:
    """The bytes of ``path``, one of our files (a ``what``); a missing, unreadable or directory path refused in one
    line naming it."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise MsliceError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise MsliceError(f"{path}: is a directory, not an mslice {what}") from None
    except OSError as exc:
        raise MsliceError(f"{path}: cannot read: {exc.strerror or exc}") from None


def load_json(path: Path, what: str, missing: str) -> Any:
    """A JSON file of ours, parsed; numbers that are not finite (NaN, Infinity) are refused, as mslice never writes
    them. Errors name the file."""
    def refuse_constant(name):
        raise ValueError(f"{name} is not a number mslice writes")

    try:
        return json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=refuse_constant)
    except FileNotFoundError:
        raise MsliceError(missing) from None
    except IsADirectoryError:
        raise MsliceError(f"{path}: is a directory, not {what}") from None
    except OSError as exc:
        raise MsliceError(f"{path}: cannot read {what}: {exc.strerror}") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise MsliceError(f"{path}: not valid {what}: {exc}") from None
