"""Read the torch zip archive of a policy file without importing torch.

``torch.save`` writes a zip archive (stored, not compressed) under one top folder::

    NAME/data.pkl                 the pickled object; tensors are persistent ids
    NAME/data/<key>               one storage each: raw little-endian float32 here
    NAME/byteorder, NAME/version, NAME/.format_version, NAME/.storage_alignment, ...

For a dict of float tensors ``data.pkl`` needs exactly three globals:
``torch._utils._rebuild_tensor_v2``, ``torch.FloatStorage`` and ``collections.OrderedDict``
(the empty backward-hooks argument). :func:`read_torch_archive` unpickles with an
allow-list of those, so a file can never run code, and its ``persistent_load`` returns
numpy views of the storages it read from the archive: importing torch costs about 1 s, and
the flight computer must start faster than that. Files written this way stay readable by
``torch.load(weights_only=True)``, and the arrays are the same bit for bit.

Every read is bounded before it happens (a hostile file costs what it weighs): the size on
disk, the central directory, each member's declared size and the total are checked before
anything is decompressed; members must be stored or deflated with a sane ratio. Every
problem is an :class:`ArchiveError` whose message is one line.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import shlex
import struct
import zipfile
from dataclasses import dataclass
from typing import Any, BinaryIO, NamedTuple

import numpy as np

#: Largest policy file accepted on disk (the biggest shipped one is under 1 MB).
MAX_FILE_BYTES = 64 << 20
#: Largest decompressed size of one archive member, and of all members together.
MAX_MEMBER_BYTES = 32 << 20
MAX_TOTAL_BYTES = 64 << 20
#: Largest pickle (the object tree; the weights are separate members).
MAX_PICKLE_BYTES = 4 << 20
#: Most members, and the largest central directory, an archive may have.
MAX_MEMBERS = 1024
MAX_CENTRAL_DIR_BYTES = 256 << 10
#: Largest decompressed/compressed ratio of a compressed member (deflated float weights
#: are about 1.1; a zip bomb is 1000 and more).
MAX_RATIO = 100

_EOCD = b"PK\x05\x06"
_ZIP64_LOCATOR = b"PK\x06\x07"
_ZIP64_EOCD = b"PK\x06\x06"
_KEY = re.compile(r"[0-9]{1,9}")


class ArchiveError(ValueError):
    """A file that is not a readable, bounded torch archive of float tensors (one line)."""


@dataclass(frozen=True)
class _StorageType:
    """What ``find_class`` returns for ``torch.<Name>Storage``: its numpy dtype, or None."""

    name: str
    dtype: str | None


#: torch's typed storage names; only float32 is flown, the others are refused by name.
_STORAGES = {"FloatStorage": "float32"} | {n: None for n in (
    "DoubleStorage", "HalfStorage", "BFloat16Storage", "LongStorage", "IntStorage",
    "ShortStorage", "CharStorage", "ByteStorage", "BoolStorage", "ComplexFloatStorage",
    "ComplexDoubleStorage", "UntypedStorage")}


class _Storage(NamedTuple):
    """A storage read from the archive (a tuple: pickle's BUILD cannot alter it)."""

    key: str
    array: np.ndarray


class Tensor(NamedTuple):
    """A tensor as read from the archive: a contiguous float32 numpy array."""

    array: np.ndarray


def _hooks() -> dict:
    """Stands in for ``collections.OrderedDict`` (called with no argument by torch)."""
    return {}


def _rebuild_tensor_v2(storage: Any, offset: Any, size: Any, stride: Any,
                       requires_grad: Any = False, hooks: Any = None, metadata: Any = None) -> Tensor:
    """``torch._utils._rebuild_tensor_v2`` for contiguous float32 tensors, on numpy."""
    if not isinstance(storage, _Storage):
        raise ArchiveError(f"expected a tensor storage, got {type(storage).__name__}")
    if not (isinstance(size, tuple) and isinstance(stride, tuple) and len(size) == len(stride)
            and len(size) <= 8 and all(type(v) is int and v >= 0 for v in size + stride)):
        raise ArchiveError(f"expected a tensor size and stride (tuples of integers >= 0), got "
                           f"{size!r:.60} / {stride!r:.60}")
    if type(offset) is not int or offset < 0:
        raise ArchiveError(f"expected a storage offset >= 0, got {offset!r:.40}")
    if hooks not in (None, {}) or metadata not in (None, {}) or type(requires_grad) is not bool:
        raise ArchiveError("expected a plain tensor (no backward hooks, no metadata), got "
                           f"hooks {hooks!r:.40}, metadata {metadata!r:.40}")
    numel = 1
    for v in size:
        numel *= v
    contiguous, step = [], 1
    for v in reversed(size):
        contiguous.append(step)
        step *= v
    contiguous.reverse()
    if numel and any(s != c for s, c, n in zip(stride, contiguous, size) if n != 1):
        raise ArchiveError(f"expected a contiguous tensor, got size {size} with stride {stride}")
    flat = storage.array
    if offset + numel > flat.size:
        raise ArchiveError(f"expected a tensor inside its storage ({flat.size} elements), got "
                           f"offset {offset} + {numel} elements")
    return Tensor(flat[offset:offset + numel].reshape(size))


class _Unpickler(pickle.Unpickler):
    """Allows torch's three globals for a dict of tensors; anything else is refused."""

    def __init__(self, data: bytes, archive: "_Archive"):
        super().__init__(io.BytesIO(data))
        self.archive = archive

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if (module, name) == ("collections", "OrderedDict"):
            return _hooks
        if module in ("torch", "torch.storage") and name in _STORAGES:
            return _StorageType(name, _STORAGES[name])
        raise ArchiveError(f"expected only tensors and plain data, got a reference to "
                           f"{module:.40}.{name:.40}; not loaded (nothing was run)")

    def persistent_load(self, pid: Any) -> _Storage:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise ArchiveError(f"expected a storage reference ('storage', type, key, location, "
                               f"size), got {pid!r:.80}")
        _, kind, key, location, numel = pid
        if not isinstance(kind, _StorageType):
            raise ArchiveError(f"expected a torch storage type, got {kind!r:.40}")
        if kind.dtype is None:
            raise ArchiveError(f"expected float32 tensors (torch.FloatStorage), got torch.{kind.name}")
        if not (isinstance(key, str) and _KEY.fullmatch(key)) or not isinstance(location, str) \
                or type(numel) is not int or numel < 0:
            raise ArchiveError(f"expected a storage key, location and size, got {pid[2:]!r:.80}")
        return self.archive.storage(key, kind.dtype, numel)


class _Archive:
    """The validated member table of one archive, and the storages read from it."""

    def __init__(self, f: BinaryIO, size: int):
        _check_central_directory(f, size)
        try:
            self.zip = zipfile.ZipFile(f)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError, OSError) as exc:
            raise ArchiveError(f"expected a zip archive, got an unreadable one ({_first(exc)})") from None
        infos = self.zip.infolist()
        if not infos or len(infos) > MAX_MEMBERS:
            raise ArchiveError(f"expected 1..{MAX_MEMBERS} archive members, got {len(infos)}")
        if {"data", "policy.pth"} <= {i.filename for i in infos}:  # SB3's save(): nothing read from it
            name = str(getattr(f, "name", "") or "CHECKPOINT.zip")
            out = name[:-4] + ".pt" if name.endswith(".zip") else name + ".pt"
            raise ArchiveError(f"got a stable-baselines3 checkpoint (a whole SB3 model): run "
                               f"`rlpilot export {shlex.quote(name)} --out {shlex.quote(out)}` first")
        self.prefix = infos[0].filename.split("/", 1)[0]
        total = 0
        self.members: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            name = info.filename
            if not name.startswith(self.prefix + "/") or name in self.members:
                raise ArchiveError(f"expected members under one folder {self.prefix!r:.40}, "
                                   f"got {name!r:.60}")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise ArchiveError(f"{name:.60}: expected a stored or deflated member, got "
                                   f"compression method {info.compress_type}")
            if info.file_size > MAX_MEMBER_BYTES:
                raise ArchiveError(f"{name:.60}: expected at most {MAX_MEMBER_BYTES >> 20} MiB "
                                   f"decompressed per member, got {info.file_size} bytes declared; "
                                   "nothing decompressed")
            if info.compress_type == zipfile.ZIP_DEFLATED and \
                    info.file_size > MAX_RATIO * max(info.compress_size, 1):
                raise ArchiveError(f"{name:.60}: expected a compression ratio of at most "
                                   f"{MAX_RATIO}, got {info.file_size} bytes from "
                                   f"{info.compress_size}; nothing decompressed")
            total += info.file_size
            self.members[name[len(self.prefix) + 1:]] = info
        if total > MAX_TOTAL_BYTES:
            raise ArchiveError(f"expected at most {MAX_TOTAL_BYTES >> 20} MiB decompressed in all, "
                               f"got {total} bytes declared; nothing decompressed")
        self.storages: dict[str, _Storage] = {}
        order = self.text("byteorder") if "byteorder" in self.members else "little"
        if order not in ("little", "big"):
            raise ArchiveError(f"expected byteorder 'little' or 'big', got {order!r:.20}")
        self.byteorder = "<" if order == "little" else ">"

    def read(self, name: str, limit: int = MAX_MEMBER_BYTES) -> bytes:
        info = self.members.get(name)
        if info is None:
            raise ArchiveError(f"expected a member {self.prefix}/{name}, got none")
        if info.file_size > limit:
            raise ArchiveError(f"{self.prefix}/{name}: expected at most {limit} bytes, got "
                               f"{info.file_size}")
        try:
            with self.zip.open(info) as m:
                data = m.read(info.file_size + 1)
        except (zipfile.BadZipFile, ValueError, EOFError, OSError, RuntimeError) as exc:  # RuntimeError: zipfile refusing a compression method
            raise ArchiveError(f"{self.prefix}/{name}: expected a readable member, got "
                               f"{_first(exc)}") from None
        if len(data) != info.file_size:
            raise ArchiveError(f"{self.prefix}/{name}: expected {info.file_size} bytes, got {len(data)}")
        return data

    def text(self, name: str) -> str:
        try:
            return self.read(name, 64).decode("ascii").strip()
        except UnicodeDecodeError:
            raise ArchiveError(f"{self.prefix}/{name}: expected ASCII text, got bytes") from None

    def storage(self, key: str, dtype: str, numel: int) -> _Storage:
        if key in self.storages:
            s = self.storages[key]
            if s.array.size != numel:
                raise ArchiveError(f"storage {key}: expected one size, got {s.array.size} and {numel}")
            return s
        dt = np.dtype(dtype).newbyteorder(self.byteorder)
        data = self.read(f"data/{key}")
        if len(data) != numel * dt.itemsize:
            raise ArchiveError(f"storage {key}: expected {numel} x {dt.itemsize} bytes, got {len(data)}")
        arr = np.frombuffer(data, dtype=dt).astype(np.dtype(dtype), copy=True)
        arr.flags.writeable = False
        s = self.storages[key] = _Storage(key, arr)
        return s


def _first(exc: BaseException) -> str:
    text = str(exc).strip()
    return (text.splitlines()[0] if text else type(exc).__name__)[:100]


def _check_central_directory(f: BinaryIO, size: int) -> None:
    """Bound the central directory (zipfile parses all of it) before zipfile reads it."""
    tail_len = min(size, 22 + 65535)
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    i = tail.rfind(_EOCD)
    if i < 0 or len(tail) - i < 22:
        raise ArchiveError("expected a zip archive, got no end-of-archive record")
    entries, cd_size = struct.unpack("<HI", tail[i + 10:i + 16])
    if entries == 0xFFFF or cd_size == 0xFFFFFFFF:  # zip64 (torch always writes one)
        j = i - 20
        if j < 0 or tail[j:j + 4] != _ZIP64_LOCATOR:
            raise ArchiveError("expected a zip64 locator before the end record, got none")
        (offset,) = struct.unpack("<Q", tail[j + 8:j + 16])
        if offset + 56 > size:
            raise ArchiveError(f"expected a zip64 end record inside the file, got offset {offset}")
        f.seek(offset)
        rec = f.read(56)
        if rec[:4] != _ZIP64_EOCD:
            raise ArchiveError("expected a zip64 end record, got none")
        entries, cd_size = struct.unpack("<QQ", rec[32:48])
    if entries > MAX_MEMBERS or cd_size > MAX_CENTRAL_DIR_BYTES:
        raise ArchiveError(f"expected at most {MAX_MEMBERS} members in a central directory of at "
                           f"most {MAX_CENTRAL_DIR_BYTES >> 10} KiB, got {entries} members in "
                           f"{cd_size} bytes")
    f.seek(0)


def read_torch_archive(f: BinaryIO) -> Any:
    """Unpickle a ``torch.save`` archive from ``f`` (a file open for binary reading).

    Tensors come back as :class:`Tensor` (a read-only float32 array in ``.array``); lists,
    dicts, strings and numbers as themselves. Raises :class:`ArchiveError`."""
    size = os.fstat(f.fileno()).st_size
    if size > MAX_FILE_BYTES:
        raise ArchiveError(f"expected at most {MAX_FILE_BYTES >> 20} MiB, got {size} bytes; not read")
    if f.read(4) != b"PK\x03\x04":
        raise ArchiveError(f"expected a torch zip archive, got {size} bytes that are not one")
    archive = _Archive(f, size)
    version = archive.text("version") if "version" in archive.members else ""
    if not (version.isdigit() and 1 <= int(version) <= 3):
        raise ArchiveError(f"expected torch archive version 1..3, got {version!r:.20}")
    data = archive.read("data.pkl", MAX_PICKLE_BYTES)
    try:
        return _Unpickler(data, archive).load()
    except ArchiveError:
        raise
    except RecursionError:
        raise ArchiveError("expected a shallow object tree, got one nested too deep") from None
    except Exception as exc:  # any malformed pickle: one line, never a traceback
        why = f": {_first(exc)}" if str(exc).strip() else ""
        raise ArchiveError(f"expected a readable pickle, got {type(exc).__name__}{why}") from None
