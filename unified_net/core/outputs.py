"""Output discipline shared by every command: no output equal to an input, no silent
replacement, complete-or-absent files and folders.

In: the paths a command will write (and the ones it reads). Out: an `OutputError` naming the
path when one would destroy something, else a temporary path beside each target that is
renamed into place only when the command has finished writing it.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


class OutputError(ValueError):
    """An output path that cannot or must not be written; the message names it."""


def temp_beside(path: Path) -> Path:
    """A unique hidden name in the target's folder (same file system: the final rename is
    atomic); the suffix is kept, as some writers (rerun) go by it."""
    return path.parent / f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}"


def stale_temps(folder: Path) -> list[Path]:
    """Temporaries left in `folder` by a write that was killed (SIGKILL, power cut)."""
    return sorted(p for p in folder.glob(".*.tmp*") if ".tmp" in p.name)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _fsync_dir(folder: Path) -> None:
    if os.name != "posix":
        return  # directories cannot be opened for fsync on Windows
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def staged(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path` for the caller to write (a file, or a folder it
    creates); on success it replaces `path` in one rename, on any exception (Ctrl-C and
    SIGTERM included) it is removed and `path` is left as it was."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{path}: cannot create its folder {path.parent}: {err.strerror or err}") from None
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: cannot write into {path.parent}")
    tmp = temp_beside(path)
    try:
        yield tmp
        if tmp.is_dir() and path.is_dir():
            # A non-empty folder cannot be renamed over: move the old one aside first.
            old = temp_beside(path)
            os.replace(path, old)
            os.replace(tmp, path)
            _remove(old)
        else:
            os.replace(tmp, path)
        _fsync_dir(path.parent)  # makes the rename itself survive a power cut
    except BaseException:
        _remove(tmp)
        raise


def atomic_write(path: str | Path, write) -> None:
    """Write through `write(binary file object)` into a temporary beside `path`, flush, fsync
    and rename, so a crash never leaves a half-written file and the old one stays until then."""
    with staged(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, unlike mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b) or a.resolve() == b.resolve()
    except OSError:
        return False


def check_outputs(outputs: dict[str, str | Path], inputs: Iterable[str | Path] = (), overwrite: bool = False) -> None:
    """Refuse (OutputError naming the flag and path) an output that is also an input or
    another output, that is an existing folder, or an existing file without `overwrite`;
    checked before any work, so a refusal costs nothing. `outputs`: flag -> path; inputs
that are None (a default model) are ignored."""
    inputs = [Path(p) for p in inputs if p is not None]
    seen: dict[str, Path] = {}
    for flag, out in outputs.items():
        out = Path(out)
        for src in inputs:
            if _same(out, Path(src)):
                raise OutputError(f"{flag} {out}: is the input {src}; write the output elsewhere")
        for other_flag, other in seen.items():
            if _same(out, other):
                raise OutputError(f"{flag} {out}: the same path as {other_flag}; give each output its own file")
        if out.is_dir():
            raise OutputError(f"{flag} {out}: is a folder; give a file name")
        if out.exists() and not overwrite:
            raise OutputError(f"{flag} {out}: already exists (pass --overwrite to replace it)")
        parent = next((p for p in out.parents if p.exists()), None)
        if parent is not None and (not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK)):
            raise OutputError(f"{flag} {out}: cannot write into {parent}")
        seen[flag] = out
