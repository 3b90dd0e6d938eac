"""Atomic file writes: a temp file in the same folder, fsync, rename.

An error at any point leaves the destination as it was (absent or the old
file) and no temp file behind.  `write_atomic_all` writes a set of files
all or nothing: every temp file is written first, and every destination
that exists is kept aside (a hard link to it, or a copy, beside it); only
then are the temps renamed into place.  On any failure before the renames
every temp is removed and no destination is touched; when a rename fails
(an immutable file, a folder the file system refuses), the renames done
before are rolled back from what was kept aside, in reverse order, and
destinations that did not exist are removed again.  What was kept aside
is removed once every rename succeeded.

Targets.  A destination that exists must be a regular file, or a symbolic
link to one (or to nowhere yet): a device node, FIFO, socket or directory
is refused with a `FileError` (renaming over it would replace the node
with a regular file).  A symbolic link is written through, deliberately:
its target is replaced atomically (the temp file is made in the target's
folder) and the link stays a link, as ``>`` in a shell would write it.
`check_writable` runs these checks without writing, so a command can
refuse a bad output before it starts its work.

Inputs.  `refuse_overwriting_inputs` refuses (`UsageError`, exit 2) an
output that is one of the command's own input files, however the two
paths are spelled (``./``, symbolic links, hard links): an existing output
is compared with each existing input by ``(st_dev, st_ino)``.
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
import tempfile

from .errors import FileError, UsageError
from .textfile import quote_untrusted


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write `data` (text as UTF-8) to `path` atomically."""
    write_atomic_all([(path, data)])


def write_atomic_all(files) -> None:
    """Write every ``(path, data)`` of `files`, all or nothing (see the module docstring).

    A path given twice is refused: one of the two would be lost.
    """
    files = [(os.fspath(p), d) for p, d in files]
    targets = [check_writable(p) for p, _ in files]
    seen: dict[str, str] = {}
    for (path, _), target in zip(files, targets):
        if target in seen:
            raise FileError(f"{path}: given twice as an output (also as {seen[target]})")
        seen[target] = path
    temps: list[str] = []
    kept: list[str | None] = []  # per file: the old destination kept aside, or None (there was none)
    done: list[tuple[str, str | None]] = []  # renamed so far: (target, kept aside)
    try:
        for (path, data), target in zip(files, targets):
            temps.append(_write_temp(path, target, data))
        for (path, _), target in zip(files, targets):
            kept.append(_keep_aside(path, target))
        for i, ((path, _), target) in enumerate(zip(files, targets)):
            try:
                os.replace(temps[i], target)
            except OSError as exc:
                stuck = _roll_back(done)
                kept = [k for k in kept if k not in stuck]  # an old file not put back stays where it was kept
                why = f"{path}: cannot write: {exc.strerror or exc}"
                if stuck:
                    why += f"; the old {', '.join(quote_untrusted(t) for t, _ in done)} could not all be put back: " \
                           f"kept as {', '.join(quote_untrusted(k) for k in stuck)}"
                elif done:
                    why += " (none of the outputs was replaced)"
                raise FileError(why) from None
            temps[i] = ""
            done.append((target, kept[i]))
    finally:
        for leftover in temps + [k for k in kept if k]:
            if leftover:
                _unlink_quietly(leftover)


def check_writable(path: str | os.PathLike) -> str:
    """The file a write to `path` replaces (symbolic links followed), or FileError why it cannot be written.

    Checks that the destination, if it exists, is a regular file (through
    links), and that its folder exists and can be written to.
    """
    path = os.fspath(path)
    if not path:
        raise FileError("an output file name is empty")
    target = os.path.realpath(path)
    try:
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise FileError(f"{path}: cannot write: {exc.strerror or exc}") from None
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise FileError(f"{path}: cannot write: {_kind(info.st_mode)}, not a regular file (mavplan replaces only files)")
    folder = os.path.dirname(target) or "."
    if not os.path.isdir(folder):
        raise FileError(f"{path}: cannot write: folder {os.path.dirname(path) or '.'} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise FileError(f"{path}: cannot write: folder {os.path.dirname(path) or '.'} is not writable")
    return target


def _file_key(path) -> tuple[int, int] | None:
    """(device, inode) of the file `path` names; None for no path or one that cannot be stat'ed."""
    if path is None:
        return None
    try:
        info = os.stat(path)
    except (OSError, ValueError):
        return None
    return info.st_dev, info.st_ino


def refuse_overwriting_inputs(outputs, inputs) -> None:
    """UsageError when an output path names the same file as an input (see the module docstring).

    `outputs` and `inputs` are ``(label, path)`` pairs, the label being how the
    command line names the file (``-o``, ``--trajectory``, ``SCENARIO``); a
    path that is None, or that does not exist, is skipped (a missing output
    cannot be an input; a missing input is said when it is read).
    """
    ins = [(label, path, key) for label, path in inputs if (key := _file_key(path)) is not None]
    for out_label, out_path in outputs:
        out_key = _file_key(out_path)
        if out_key is None:
            continue
        for in_label, in_path, key in ins:
            if out_key == key:
                same = "" if os.fspath(out_path) == os.fspath(in_path) else f" ({quote_untrusted(os.fspath(in_path))})"
                raise UsageError(f"{out_label} {quote_untrusted(os.fspath(out_path))} is the input {in_label}{same}: "
                                 "refusing to write over an input; give another output name")


def _keep_aside(path: str, target: str) -> str | None:
    """A second name for the file at `target` (a hard link, or a copy where links are refused), or None when
    there is no file there yet; FileError when it cannot be kept."""
    if not os.path.lexists(target):
        return None
    folder, base = os.path.split(target)
    for _ in range(100):
        aside = os.path.join(folder, f".{base}.{secrets.token_hex(6)}.old")
        try:
            os.link(target, aside)
            return aside
        except FileExistsError:
            continue
        except OSError:
            break  # no hard links here (or not to this file): a copy
    try:
        fd, aside = tempfile.mkstemp(prefix=f".{base}.", suffix=".old", dir=folder or ".")
        os.close(fd)
        shutil.copy2(target, aside)
    except OSError as exc:
        raise FileError(f"{path}: cannot write: cannot keep the old file aside: {exc.strerror or exc}") from None
    return aside


def _roll_back(done: list[tuple[str, str | None]]) -> list[str]:
    """Undo the renames of `done`, last first: the old file back, or the new one removed where there was none.

    Returns the kept-aside files that could not be put back (they must not be removed).
    """
    stuck = []
    for target, aside in reversed(done):
        try:
            if aside is None:
                os.unlink(target)
            else:
                os.replace(aside, target)
        except OSError:
            if aside is not None:
                stuck.append(aside)
    return stuck


def _unlink_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _write_temp(path: str, target: str, data: str | bytes) -> str:
    payload = data.encode("utf-8") if isinstance(data, str) else data
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(target)}.", suffix=".tmp",
                                   dir=os.path.dirname(target))
    except OSError as exc:
        raise FileError(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a mission file is for everyone to read
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise FileError(f"{path}: cannot write: {exc.strerror or exc}") from None
        raise
    return tmp


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return f"it is {name}"
    return "it is a special file"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
