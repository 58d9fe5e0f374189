"""Files and folders a user keeps (calibrations, reports, agents), written whole, and the checks
that refuse an output path before the work that would fill it.

- `atomic_write_bytes` / `atomic_write_text`: a kept file is either the old one or the complete
  new one, never half of each.
- `folder_written_whole`: a kept folder is built in a sibling (`NAME.partial`) and renamed into
  place when complete; an interrupted write leaves the old folder as it was.
- `check_output_file` / `check_output_dir`: `OutputPathError` (one line, naming the path) when a
  path cannot be written: a folder where a file is expected or the reverse, a read-only place.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that cannot be written, found before any work."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write to a temporary file in the same folder, fsync, give it the usual permissions
    (mkstemp makes 0o600), then rename it over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _new_file_mode() -> int:
    """What open() would give a new file: 0o666 less the umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


# ---- checks before the work -------------------------------------------------------------------


def _writable_folder(target: Path, what: str) -> None:
    """The nearest existing folder above `target` must be a folder we can create files in."""
    path = target.absolute().parent
    probe = path
    while not os.path.lexists(probe):
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputPathError(f"{what} {target}: {probe} is a file, not a folder")
    try:  # the real test: permissions, read-only file systems, ACLs, root or not
        fd, tmp = tempfile.mkstemp(prefix=".dijit-write-test.", dir=probe)
    except OSError as exc:
        raise OutputPathError(f"{what} {target}: cannot write in {probe} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | os.PathLike, what: str = "output file", *, suffixes: tuple[str, ...] = ()) -> Path:
    """`path` as a Path if a file can be written there (replacing a file already there);
    OutputPathError otherwise. `suffixes` (lower case, with the dot) limits the extension."""
    path = Path(path)
    if str(path) == "" or path.name in ("", ".", ".."):
        raise OutputPathError(f"{what} {str(path)!r} names no file")
    if suffixes and path.suffix.lower() not in suffixes:
        raise OutputPathError(f"{what} {path} must end in one of {', '.join(suffixes)}")
    if path.is_dir():
        raise OutputPathError(f"{what} {path} is a folder; give a file name")
    _writable_folder(path, what)
    return path


def check_output_dir(
    path: str | os.PathLike, what: str = "output folder", *, replaceable: Callable[[Path], bool] | None = None
) -> Path:
    """`path` as a Path if a folder can be written there; OutputPathError otherwise.

    An existing folder is accepted when it is empty or `replaceable(path)` says it holds an
    earlier output of the same kind (it is then replaced whole, see `folder_written_whole`)."""
    path = Path(path)
    if str(path) == "":
        raise OutputPathError(f"{what} '' names no folder")
    if os.path.lexists(path):
        if not path.is_dir():
            raise OutputPathError(f"{what} {path} is a file, not a folder")
        if any(path.iterdir()) and not (replaceable is not None and replaceable(path)):
            raise OutputPathError(
                f"{what} {path} exists and holds other files; give a new or empty folder"
                if replaceable is None
                else f"{what} {path} holds files that are not an earlier {what} of this kind; "
                "give a new or empty folder"
            )
    _writable_folder(path, what)  # the new folder is built beside it, then renamed
    return path


# ---- folders written whole --------------------------------------------------------------------


@contextlib.contextmanager
def folder_written_whole(path: str | os.PathLike, *, keep_on_error: bool = False) -> Iterator[Path]:
    """Yield a fresh sibling folder `NAME.partial` to fill; on success it replaces `path` (an old
    folder is moved aside and removed only once the new one is in place). On an exception,
    KeyboardInterrupt included, `path` is left exactly as it was; the sibling is removed, or kept
    for inspection with `keep_on_error` (the next write to `path` clears it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    work = staging_folder(path)
    if os.path.lexists(work):
        if work.is_dir() and not work.is_symlink():
            shutil.rmtree(work)
        else:
            work.unlink()
    work.mkdir()
    try:
        yield work
        _move_into_place(work, path)
    except BaseException:
        if not keep_on_error:
            shutil.rmtree(work, ignore_errors=True)
        raise


def staging_folder(path: str | os.PathLike) -> Path:
    """Where `folder_written_whole(path)` builds the new folder."""
    path = Path(path)
    return path.parent / f"{path.name}.partial"


def _move_into_place(work: Path, path: Path) -> None:
    """Rename `work` to `path`; an existing `path` is renamed aside first and removed after."""
    old = None
    if os.path.lexists(path):
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old.", dir=path.parent))
        os.rmdir(old)
        os.replace(path, old)
    try:
        os.replace(work, path)
    except OSError as exc:
        if old is not None and exc.errno != errno.EXDEV:
            os.replace(old, path)  # put the old one back
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
