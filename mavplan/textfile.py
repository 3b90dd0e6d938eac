"""Reading an untrusted text file: size-limited, UTF-8 (a BOM is allowed).

Scenarios and mission files are read the same way; each caller names the
error it raises for a file that is too big or not text (`bad`) and for a
file that cannot be read at all (`unreadable`), and what to call the file.
"""

from __future__ import annotations

import os

from .errors import MavplanError


def read_text_limited(path, max_bytes: int, *, bad: type[MavplanError], unreadable: type[MavplanError],
                      what: str = "") -> str:
    """The text of `path`, or one-line errors naming the file: too big, unreadable, not UTF-8."""
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > max_bytes:
            raise bad(f"{path}: file is {size} bytes, more than the {max_bytes} allowed")
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise unreadable(f"{path}: cannot read{' ' + what if what else ''}: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:  # it grew while we looked
        raise bad(f"{path}: file is more than the {max_bytes} bytes allowed")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise bad(f"{path}: not UTF-8 text (byte {exc.start})") from None
