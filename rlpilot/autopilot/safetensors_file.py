"""A bounded safetensors file of float32 tensors, read and written with numpy.

The container of a policy file (:mod:`rlpilot.autopilot.policy_file`) is a plain
`safetensors <https://github.com/huggingface/safetensors>`_ file::

    8 bytes      N, the header's length (unsigned, little-endian)
    N bytes      the header, JSON: {"__metadata__": {str: str, ...},
                                    NAME: {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ...}
    the rest     the tensors' bytes, back to back, at their offsets

There is no code in it to run (it is JSON and raw numbers), and every read is bounded
before it happens: the file is opened without blocking and refused unless it is a regular
file of at most :data:`MAX_FILE_BYTES`; the header must be at most :data:`MAX_HEADER_BYTES`
and nested at most :data:`MAX_HEADER_DEPTH` deep (measured on the text before it is
parsed); every tensor float32, of at most 2 dimensions, its offsets contiguous with the
others'; names unique (a JSON object with a repeated key is refused, also in the
metadata). The data is read (with ``safetensors.numpy``) only after the caller has
checked the header (:func:`read_tensors`). Every problem is a :class:`ContainerError`
whose message is one line.
"""

from __future__ import annotations

import json
import os
import re
import stat
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterator

import numpy as np

#: Largest file accepted (a network at policy_file's bounds, 2 M float32 parameters, is 8 MB).
MAX_FILE_BYTES = 16 << 20
#: Largest JSON header (the shipped policies': about 5 KB).
MAX_HEADER_BYTES = 256 << 10
#: Deepest nesting of the header: the object, a tensor's entry, its shape.
MAX_HEADER_DEPTH = 3
#: Most tensors in one file, most dimensions of one tensor.
MAX_TENSORS = 64
MAX_NDIM = 2
MAX_NAME_CHARS = 200
DTYPE = "F32"  # safetensors' name of float32, the only one flown

ZIP_MAGIC = b"PK\x03\x04"
_STRING = re.compile(r'"(?:[^"\\]|\\.)*(?:"|\Z)', re.S)  # a string, or an unterminated one to the end


class ContainerError(ValueError):
    """A file that is not a bounded safetensors file of float32 tensors (one line)."""


class ForeignFile(ContainerError):
    """A zip archive (a torch ``.pt``, an SB3 checkpoint) or a pickle: ``kind`` says which
    (``torch``, ``sb3``, ``zip``, ``pickle``)."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class TensorInfo:
    """A tensor's header entry."""

    shape: tuple[int, ...]
    begin: int
    end: int


@dataclass(frozen=True)
class Header:
    """A checked header: the metadata (strings), the tensors in file order, where the data
    starts, how many bytes of it the tensors cover and how many the file has."""

    metadata: dict[str, str]
    tensors: dict[str, TensorInfo]
    data_start: int
    data_bytes: int
    file_bytes: int


def json_depth(text: str) -> int:
    """How deep ``[``/``{`` nest in JSON text, outside its strings (linear time, no parse)."""
    bare = _STRING.sub("", text).encode("utf-8", "replace")
    b = np.frombuffer(bare, dtype=np.uint8)
    step = np.isin(b, (ord("["), ord("{"))).astype(np.int64) - np.isin(b, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def _unique(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise ContainerError(f"expected unique names in a JSON object, got {k!r:.60} twice")
        out[k] = v
    return out


def _no_constant(name: str) -> float:
    raise ContainerError(f"expected finite numbers in JSON, got {name}")


def loads_bounded(text: str, what: str, max_depth: int, depth_name: str):
    """JSON text nested at most ``max_depth`` deep (checked first), no repeated key in any
    object, no NaN/Infinity; ContainerError (one line) otherwise."""
    depth = json_depth(text)
    if depth > max_depth:
        raise ContainerError(f"{what}: expected JSON nested at most {max_depth} deep ({depth_name}), got {depth}")
    try:
        return json.loads(text, object_pairs_hook=_unique, parse_constant=_no_constant)
    except ContainerError as exc:
        raise ContainerError(f"{what}: {exc}") from None
    except (ValueError, RecursionError) as exc:
        raise ContainerError(f"{what}: expected JSON text, got a parse error ({str(exc)[:80]})") from None


@contextmanager
def open_bounded(path: str | Path) -> Iterator[tuple[BinaryIO, int]]:
    """The file at ``path`` opened for reading, and its size: refused (ContainerError, or
    FileNotFoundError for no file) unless the opened file is regular and at most
    :data:`MAX_FILE_BYTES`. Opening does not block (a FIFO, a device)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise ContainerError(f"expected a regular file, got {_kind(st.st_mode)}; not read")
        if st.st_size > MAX_FILE_BYTES:
            raise ContainerError(f"expected a file of at most {MAX_FILE_BYTES >> 20} MiB (MAX_FILE_BYTES), got "
                                 f"{st.st_size} bytes; not read")
        yield f, st.st_size


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _foreign(head: bytes) -> ForeignFile | None:
    if head.startswith(ZIP_MAGIC):
        n = int.from_bytes(head[26:28], "little")
        first = head[30:30 + n].decode("utf-8", "replace")
        if first == "data":
            return ForeignFile("sb3", "got a stable-baselines3 checkpoint (a whole SB3 model)")
        if first.endswith("data.pkl"):
            return ForeignFile("torch", "got a torch .pt file (a pickle in a zip)")
        return ForeignFile("zip", f"got a zip archive (first member {first[:60]!r})")
    if head[:1] == b"\x80" and head[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        return ForeignFile("pickle", "got a pickle")
    return None


def read_header(f: BinaryIO, size: int) -> Header:
    """Read and check the header of the file ``f`` (``size`` bytes, at its start); reads
    nothing of the data. A zip or pickle is a :class:`ForeignFile`."""
    head = f.read(min(size, 64))
    foreign = _foreign(head)
    if foreign is not None:
        raise foreign
    if len(head) < 8:
        raise ContainerError(f"expected a safetensors file (8-byte header length, JSON header, data), got {size} bytes")
    n = int.from_bytes(head[:8], "little")
    if n > MAX_HEADER_BYTES:
        raise ContainerError(f"expected a safetensors header of at most {MAX_HEADER_BYTES >> 10} KiB "
                             f"(MAX_HEADER_BYTES), got {n} bytes declared; not read")
    if 8 + n > size:
        raise ContainerError(f"expected a header of {n} bytes (as declared) inside the file, got a file of {size} bytes")
    f.seek(8)
    raw = f.read(n)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ContainerError("header: expected UTF-8 JSON text, got bytes that are not") from None
    header = loads_bounded(text, "header", MAX_HEADER_DEPTH, "MAX_HEADER_DEPTH")
    if not isinstance(header, dict):
        raise ContainerError(f"header: expected a JSON object, got {type(header).__name__}")
    meta = header.pop("__metadata__", {})
    if not (isinstance(meta, dict) and all(isinstance(v, str) for v in meta.values())):
        raise ContainerError("header __metadata__: expected an object of strings, got "
                             f"{type(meta).__name__} {json.dumps(meta)[:60]}")
    if len(header) > MAX_TENSORS:
        raise ContainerError(f"header: expected at most {MAX_TENSORS} tensors (MAX_TENSORS), got {len(header)}")
    tensors = {name: _entry(name, e) for name, e in header.items()}
    end = 0
    for name, t in sorted(tensors.items(), key=lambda kv: (kv[1].begin, kv[1].end)):
        if t.begin != end:
            raise ContainerError(f"tensor {name!r:.60}: expected its data at offset {end} (right after the "
                                 f"previous tensor's), got {t.begin}")
        end = t.end
    return Header(meta, tensors, 8 + n, end, size)


def _entry(name: str, e: object) -> TensorInfo:
    where = f"tensor {name!r:.60}"
    if len(name) > MAX_NAME_CHARS:
        raise ContainerError(f"{where}: expected a name of at most {MAX_NAME_CHARS} characters, got {len(name)}")
    if not (isinstance(e, dict) and set(e) == {"dtype", "shape", "data_offsets"}):
        got = sorted(map(str, e)) if isinstance(e, dict) else type(e).__name__
        raise ContainerError(f"{where}: expected the keys data_offsets, dtype, shape, got {got}"[:300])
    if e["dtype"] != DTYPE:
        raise ContainerError(f"{where}: expected dtype {DTYPE} (float32), got {str(e['dtype'])[:20]!r}")
    shape, off = e["shape"], e["data_offsets"]
    if not (isinstance(shape, list) and len(shape) <= MAX_NDIM
            and all(type(v) is int and 0 <= v < 1 << 31 for v in shape)):
        raise ContainerError(f"{where}: expected a shape of at most {MAX_NDIM} sizes >= 0, got {json.dumps(shape)[:60]}")
    if not (isinstance(off, list) and len(off) == 2 and all(type(v) is int and v >= 0 for v in off)):
        raise ContainerError(f"{where}: expected data_offsets [begin, end], got {json.dumps(off)[:60]}")
    nbytes = 4 * int(np.prod(shape, dtype=np.int64))
    if off[1] - off[0] != nbytes:
        raise ContainerError(f"{where}: expected {nbytes} bytes for shape {tuple(shape)}, got offsets {off}")
    return TensorInfo(tuple(shape), off[0], off[1])


def check_data_size(h: Header) -> None:
    """The data after the header is exactly what the tensors cover (not cut, no trailer)."""
    have = h.file_bytes - h.data_start
    if have != h.data_bytes:
        raise ContainerError(f"expected {h.data_bytes} bytes of tensor data after the header, got {have}"
                             f"{' (a cut file)' if have < h.data_bytes else ''}")


def read_tensors(f: BinaryIO, h: Header) -> dict[str, np.ndarray]:
    """The tensors of a checked header, read-only float32 arrays (``safetensors.numpy``)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    check_data_size(h)
    f.seek(0)
    buf = f.read(h.data_start + h.data_bytes + 1)
    if len(buf) != h.data_start + h.data_bytes:
        raise ContainerError(f"expected {h.data_start + h.data_bytes} bytes, read {len(buf)} (the file changed)")
    try:
        arrays = load(buf)
    except (SafetensorError, ValueError, TypeError) as exc:
        text = str(exc).strip()
        raise ContainerError(f"expected a readable safetensors file, got {type(exc).__name__}"
                             f"{': ' + text.splitlines()[0][:100] if text else ''}") from None
    if set(arrays) != set(h.tensors):
        raise ContainerError(f"expected the tensors {sorted(h.tensors)[:8]}, read {sorted(arrays)[:8]}"[:300])
    out = {}
    for name, info in h.tensors.items():
        a = arrays[name]
        if a.dtype != np.float32 or a.shape != info.shape:
            raise ContainerError(f"tensor {name!r:.60}: expected float32 {info.shape}, read {a.dtype} {a.shape}")
        a = np.ascontiguousarray(a)
        a.flags.writeable = False
        out[name] = a
    return out


def write(path: str | Path, tensors: dict[str, np.ndarray], metadata: dict[str, str]) -> None:
    """Write ``tensors`` (as float32) and ``metadata`` as a safetensors file, atomically
    (:func:`rlpilot.errors.write_atomic`: never through a planted link)."""
    from safetensors.numpy import save

    from rlpilot.errors import write_atomic

    data = save({k: np.ascontiguousarray(v, dtype=np.float32) for k, v in tensors.items()}, metadata=metadata)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(p, data)
