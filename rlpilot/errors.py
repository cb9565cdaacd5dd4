"""Exceptions shared across rlpilot's packages, and the two bounds every message and every
configuration file read go through (the lowest module: it imports nothing of rlpilot).

- :class:`CliError`: a user error on the command line or in a file it names; the
  ``rlpilot`` entry point prints it as one line and exits with status 2.
- :func:`bounded_repr`: a value from a file or the network shown in a message, with the
  work bounded before any text is built (a YAML alias bomb or a 1 MB string costs what
  the message shows, never its whole repr).
- :func:`read_small_file`: a configuration file read only if it is a regular file of at
  most ``bound`` bytes (a FIFO, ``/dev/zero``, a directory or a huge file is refused
  without being read, and opening it cannot block).
- :func:`write_atomic`: a file replaced atomically through a unique temp file in its own
  directory, opened without following links (a planted ``FILE.tmp`` link is irrelevant).
"""

from __future__ import annotations

import os
import reprlib
import stat

#: how many characters of an untrusted value a message shows
SHOW_CHARS = 60


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Bounded(reprlib.Repr):
    """reprlib with every dimension bounded: depth, items per container, string length,
    and integers summarised by their size instead of converted (a 10**100000 would cost
    quadratic time, and Python refuses beyond 4300 digits)."""

    def __init__(self, chars: int):
        super().__init__()
        self.maxlevel = 3
        self.maxtuple = self.maxlist = self.maxarray = self.maxdict = self.maxset = self.maxfrozenset = 6
        self.maxdeque = 6
        self.maxstring = max(8, chars)
        self.maxlong = 40
        self.maxother = max(8, chars)

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<int of {x.bit_length()} bits>"
        return repr(x)

    def repr_bytes(self, x: bytes, level: int) -> str:
        return repr(x[:self.maxstring]) + ("..." if len(x) > self.maxstring else "")

    def repr_instance(self, x, level: int) -> str:
        if type(x) in (float, bool, complex, type(None)):
            return repr(x)
        return f"<{type(x).__name__}>"  # an object's own __repr__ is not trusted to be cheap


def bounded_repr(value: object, chars: int = SHOW_CHARS) -> str:
    """``repr(value)`` cut to ``chars`` characters, costing O(chars) whatever ``value``
    holds (nesting, sharing, length): containers show their first items, then ``...``."""
    try:
        text = _Bounded(chars).repr(value)
    except Exception:  # a broken __len__ or the like: still one short line
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())  # one line
    return text if len(text) <= chars else text[:max(0, chars - 3)] + "..."


def read_small_file(path: str | os.PathLike[str], bound: int, what: str) -> bytes:
    """The bytes of the regular file at ``path`` (at most ``bound`` of them). ValueError
    (one line, naming ``what`` was expected) for anything else: opened non-blocking (a FIFO
    cannot hang the start), checked on the open descriptor (no race with a rename), read
    at most ``bound`` + 1 bytes (a file growing meanwhile cannot make it read more)."""
    p = os.fspath(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise ValueError(f"expected {what} at {p!r}, cannot read it ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise ValueError(f"expected {what} (a regular file) at {p!r}, got {kind}; not read")
        if st.st_size > bound:
            raise ValueError(f"expected {what} of at most {_size(bound)} at {p!r}, got {st.st_size} bytes; not read")
        chunks, left = [], bound + 1
        while left > 0:
            try:
                b = os.read(fd, min(left, 1 << 16))
            except OSError as exc:
                raise ValueError(f"expected {what} at {p!r}, cannot read it ({exc.strerror})") from None
            if not b:
                break
            chunks.append(b)
            left -= len(b)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > bound:
        raise ValueError(f"expected {what} of at most {_size(bound)} at {p!r}, got more; not read")
    return data


def _size(n: int) -> str:
    return f"{n >> 20} MiB" if n >= 1 << 20 and not n % (1 << 20) else f"{n >> 10} KiB" if not n % 1024 \
        else f"{n} bytes"


def write_atomic(path: "os.PathLike[str] | str", text: "str | bytes") -> None:
    """Replace ``path`` with ``text`` (UTF-8, or bytes as they are): a unique temp file in the same directory (mkstemp:
    O_CREAT|O_EXCL, never through a link), the old file's permissions, fsync, rename, then
    the directory fsynced. OSError if any step fails (the temp file is removed)."""
    import tempfile

    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        mode = os.stat(path).st_mode & 0o777
    except OSError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(text.encode("utf-8") if isinstance(text, str) else text)
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:  # the rename itself survives a power cut once the directory is on disk
        dfd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass  # some file systems cannot fsync a directory; the file itself is written
