"""Output discipline shared by every command: no output equal to an input, no silent
replacement, complete-or-absent files and folders.

In: the paths a command will write (and the ones it reads). Out: an `OutputError` naming the
path when one would destroy something, else a temporary path beside each target that is
renamed into place only when the command has finished writing it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import stat
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: outputs are not locked
    fcntl = None


class OutputError(ValueError):
    """An output path that cannot or must not be written; the message names it."""


DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
NEARLY_FULL = 1 << 20  # bytes: a writer that fails without an errno (rerun's file thread) on a disk this full ran out of space


def free_space(folder: Path) -> str:
    """'12.0 KiB free in FOLDER' (the space an unprivileged writer may still use)."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return f"free space in {folder} unknown"
    free = st.f_bavail * st.f_frsize
    size = next((f"{free / 2**k:.1f} {unit}" for k, unit in ((30, "GiB"), (20, "MiB"), (10, "KiB")) if free >= 2**k), f"{free} bytes")
    return f"{size} free in {folder}"


def disk_full(err: BaseException, folder: Path | None = None) -> bool:
    """Whether `err` (or an error it was raised from or during) is a full disk or quota: an
    OSError ENOSPC / EDQUOT anywhere in its chain (torch.save raises a RuntimeError from one),
    or, given the `folder` written, a RuntimeError while less than 1 MiB is free there."""
    seen = err
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno in DISK_FULL:
            return True
        seen = seen.__cause__ or seen.__context__
    if folder is not None and isinstance(err, RuntimeError):
        try:
            st = os.statvfs(folder)
        except OSError:
            return False
        return st.f_bavail * st.f_frsize < NEARLY_FULL
    return False


def disk_full_error(path: Path, folder: Path) -> OutputError:
    """The one line for a write to `path` that found the disk full (measured before the partial
    output is removed)."""
    kept = "the previous file is untouched" if os.path.lexists(path) else "nothing was written"
    return OutputError(f"{path}: no space left on device ({free_space(folder)}); {kept}")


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
    except BaseException as err:
        full = isinstance(err, Exception) and disk_full(err, path.parent)
        message = disk_full_error(path, path.parent) if full else None  # the free space while the partial output is there
        _remove(tmp)
        if message is not None:
            raise message from None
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


def _kind(path: Path) -> str | None:
    """What `path` is after resolving links: "file", "folder", a special kind (FIFO, character
    device, ...), or None when nothing is there (a dangling link counts as a file: replacing
    it replaces the link only)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:  # nothing there, a folder in its path is a file, or a dangling link
        return "file" if os.path.lexists(path) else None
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    return {stat.S_IFCHR: "character device", stat.S_IFBLK: "block device", stat.S_IFIFO: "FIFO",
            stat.S_IFSOCK: "socket"}.get(stat.S_IFMT(mode), "special file")


def _input_conflict(out: Path, inputs: list[Path]) -> str | None:
    """Why writing `out` would destroy part of an input, or None. An input consists of the file
    it names or, for a folder (an image folder, a rosbag2 bag), every file inside it: `out` may
    not be one of them, nor lie inside such a folder, nor be a folder holding an input, nor be a
    hard or symbolic link to any file of an input."""
    out_real = out.resolve()
    for src in inputs:
        src_real = src.resolve()
        if _same(out, src):
            return f"is the input {src}"
        if src.is_dir() and src_real in out_real.parents:
            return f"is inside the input folder {src}"
        if out_real in src_real.parents:
            return f"is a folder holding the input {src}"
    try:
        target = os.stat(out)
    except OSError:
        return None  # nothing there yet: it replaces nothing
    # A link from elsewhere to a file of an input folder: compare the files themselves.
    for src in (s for s in inputs if s.is_dir()):
        for folder, _, names in os.walk(src):
            for name in names:
                try:
                    found = os.stat(os.path.join(folder, name))
                except OSError:
                    continue
                if (found.st_dev, found.st_ino) == (target.st_dev, target.st_ino):
                    return f"is the file {Path(folder) / name} of the input {src}"
    return None


def check_outputs(outputs: Mapping[str, str | Path], inputs: Iterable[str | Path | None] = (), overwrite: bool = False,
                  folders: bool = False, ours: Callable[[Path], str | None] | None = None) -> None:
    """Refuse (OutputError naming the flag and path) an output that would destroy something;
    checked before any work, so a refusal costs nothing. `outputs`: flag -> path; `inputs`: the
    files and folders the command reads (None, a default model, is ignored).

    Refused: an output that is, replaces or holds part of an input (see _input_conflict) or
    another output; a FIFO, device or socket; an existing output without `overwrite`; a place
    that cannot be written. `folders`: the outputs are folders (an existing empty one is
    written into); otherwise an existing folder is refused. `ours(path)`: for an existing
    output that `overwrite` would replace, None when this project wrote it, else why not (a
    folder is never replaced without it)."""
    inputs = [Path(p) for p in inputs if p is not None]
    seen: dict[str, Path] = {}
    for flag, out in outputs.items():
        out = Path(out)
        conflict = _input_conflict(out, inputs)
        if conflict:
            raise OutputError(f"{flag} {out}: {conflict}; write the output elsewhere")
        for other_flag, other in seen.items():
            if _same(out, other):
                raise OutputError(f"{flag} {out}: the same path as {other_flag}; give each output its own file")
        kind = _kind(out)
        if kind not in (None, "file", "folder"):
            raise OutputError(f"{flag} {out}: is a {kind}, not a regular file; give the path of a file to write")
        if kind == "folder" and not folders:
            raise OutputError(f"{flag} {out}: is a folder; give a file name")
        if kind == "file" and folders:
            raise OutputError(f"{flag} {out}: is a file; give a folder")
        if kind is not None and not (kind == "folder" and not any(out.iterdir())):  # an empty folder holds nothing to lose
            if not overwrite:
                raise OutputError(f"{flag} {out}: already exists (pass --overwrite to replace it)")
            why_not = ours(out) if ours is not None else ("a folder this command did not write" if kind == "folder" else None)
            if why_not:
                raise OutputError(f"{flag} {out}: {why_not}; not replacing it, choose another path")
        parent = next((p for p in out.parents if p.exists()), None)
        if parent is not None and (not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK)):
            raise OutputError(f"{flag} {out}: cannot write into {parent}")
        seen[flag] = out


def lock_path(out: Path) -> Path:
    """The lock file of an output: hidden, beside it."""
    return out.parent / f".{out.name}.lock"


def _lock(flag: str, out: Path, created: list[Path]) -> int:
    """Take the advisory lock of `out` (its parent folder is created, the new folders appended
    to `created`) -> the lock file's descriptor, holding this process's PID. OutputError naming
    the holder's PID when another run has it."""
    path = lock_path(out)
    created.extend(reversed([p for p in path.parents if not p.exists()]))  # outermost first
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{flag} {out}: cannot create its folder {out.parent}: {err.strerror or err}") from None
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise OutputError(f"{flag} {out}: cannot create its lock file {path}: {err.strerror or err}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise OutputError(f"{flag} {out}: another run (PID {holder}) is writing it; wait for it to end or write elsewhere") from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the run before us removed the file between our open and our lock: take the new one
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clear_stale_temps(out: Path) -> list[Path]:
    """Remove the temporaries that a killed write to `out` left beside it (see temp_beside:
    the writer's PID is in the name; only those of a process no longer running) -> them."""
    pattern = re.compile(rf"\.{re.escape(out.stem)}\.(\d+)-[0-9a-f]{{8}}\.tmp{re.escape(out.suffix)}")
    removed = []
    for p in out.parent.glob(".*.tmp*") if out.parent.is_dir() else ():
        match = pattern.fullmatch(p.name)
        if match and not _pid_alive(int(match.group(1))):
            _remove(p)
            removed.append(p)
    return removed


@contextmanager
def lock_outputs(outputs: Mapping[str, str | Path]) -> Iterator[None]:
    """Hold an advisory lock on each output (flag -> path) while the block runs, so that a
    second run to the same output fails at its start naming this one's PID; once locked, the
    stale temporaries of a killed run are removed. The lock files are removed at the end (a
    SIGKILL leaves one, which the next run takes over), and so are the folders made for the
    outputs if they are still empty (the run was refused or failed before writing)."""
    held: list[tuple[int, Path]] = []
    created: list[Path] = []
    try:
        for flag, out in outputs.items():
            if fcntl is None:
                break  # no flock (Windows): no lock
            held.append((_lock(flag, Path(out), created), lock_path(Path(out))))
        for out in outputs.values():
            clear_stale_temps(Path(out))
        yield
    finally:
        for fd, path in reversed(held):
            path.unlink(missing_ok=True)  # removed while still locked: see _lock's check
            os.close(fd)
        for folder in reversed(created):  # a refused or failed run leaves no empty folders behind
            with contextlib.suppress(OSError):
                folder.rmdir()


@contextmanager
def guard_outputs(outputs: Mapping[str, str | Path], inputs: Iterable[str | Path | None] = (), overwrite: bool = False,
                  folders: bool = False, ours: Callable[[Path], str | None] | None = None) -> Iterator[None]:
    """The one output guard of every command: check_outputs (same arguments), then lock_outputs
    for the run in the block. Checked again once locked: a run that finished in between has
    written an output that is now refused, not silently replaced."""
    inputs = list(inputs)
    check_outputs(outputs, inputs, overwrite, folders, ours)
    with lock_outputs(outputs):
        check_outputs(outputs, inputs, overwrite, folders, ours)
        yield
