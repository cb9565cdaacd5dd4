"""``rlpilot convert-policy OLD.pt [--out NEW.safetensors]``: an old policy file (``.pt``,
written by ``torch.save``) as a policy file (``.safetensors``), once.

The ``.pt`` is read with ``torch.load(weights_only=True)`` (torch's own restricted
unpickler: tensors and plain data, never code) and must be an rlpilot policy of the old
layout: ``{"format": "rlpilot-policy", "version": 1, "meta": TEXT, "tensors": {NAME:
float32 tensor}, "sha256": HEX}`` whose hash matches its content. The meta text and the
tensors are written unchanged, so the new file carries the same content hash (the same
bits); then it is loaded as the autopilot loads it. Default ``--out``: OLD with the suffix
``.safetensors``; an existing file is not overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
import zipfile
from pathlib import Path

import numpy as np

#: Largest .pt read (the old reader's cap on disk).
MAX_PT_BYTES = 64 << 20


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("policy", metavar="OLD.pt", help="old policy file (torch.save), e.g. policies/NAME.pt")
    p.add_argument("--out", default=None, help="policy file to write (default: OLD with the suffix .safetensors)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")


def main(args: argparse.Namespace) -> int:
    from rlpilot.errors import CliError

    try:
        print(convert(args.policy, args.out, force=args.force))
    except ValueError as exc:
        raise CliError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    return 0


def read_pt(path: str | Path) -> tuple[str, dict[str, np.ndarray], str]:
    """(meta text, float32 tensors, sha256) of an old ``.pt`` policy file, read with
    ``torch.load(weights_only=True)``; ValueError (one line) for anything else."""
    import torch

    from rlpilot.autopilot.policy_file import MAX_PARAMETERS
    from rlpilot.autopilot.safetensors_file import MAX_TENSORS
    from rlpilot.errors import bounded_repr

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"expected an old policy file (.pt), got no file at {str(p)!r}")
    if p.stat().st_size > MAX_PT_BYTES:
        raise ValueError(f"{p}: expected at most {MAX_PT_BYTES >> 20} MiB, got {p.stat().st_size} bytes; not read")
    if zipfile.is_zipfile(p):
        with zipfile.ZipFile(p) as z:
            if {"data", "policy.pth"} <= set(z.namelist()):
                raise ValueError(f"{p}: expected an old policy file (.pt), got a stable-baselines3 checkpoint: "
                                 "run `rlpilot export` on it instead")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's UnpicklingError for code, anything else for a bad file: one line
        text = str(exc).strip()
        raise ValueError(f"{p}: expected an old policy file torch.load(weights_only=True) reads, got "
                         f"{type(exc).__name__}{': ' + text.splitlines()[0][:120] if text else ''}") from None
    if not (isinstance(blob, dict) and blob.get("format") == "rlpilot-policy"):
        got = bounded_repr(blob.get("format")) if isinstance(blob, dict) else type(blob).__name__
        raise ValueError(f"{p}: expected format 'rlpilot-policy', got {got}")
    if blob.get("version") != 1:
        raise ValueError(f"{p}: expected policy format version 1, got {bounded_repr(blob.get('version'))}")
    meta, tensors, digest = blob.get("meta"), blob.get("tensors"), blob.get("sha256")
    if not (isinstance(meta, str) and isinstance(tensors, dict) and isinstance(digest, str)):
        raise ValueError(f"{p}: expected meta (text), tensors (a dict) and sha256 (text), got keys "
                         f"{bounded_repr(list(blob)[:8])}")
    if len(tensors) > MAX_TENSORS:
        raise ValueError(f"{p}: expected at most {MAX_TENSORS} tensors, got {len(tensors)}")
    arrays: dict[str, np.ndarray] = {}
    total = 0
    for name, t in tensors.items():
        if not (isinstance(name, str) and isinstance(t, torch.Tensor) and t.dtype == torch.float32):
            raise ValueError(f"{p}: expected float32 tensors named by strings, got {bounded_repr(name)}: "
                             f"{bounded_repr(getattr(t, 'dtype', type(t).__name__))}")
        total += t.numel()  # before any copy: a stride-0 tensor may claim terabytes
        if total > MAX_PARAMETERS:
            raise ValueError(f"{p}: expected at most {MAX_PARAMETERS:,} parameters (MAX_PARAMETERS), got more")
        arrays[name] = t.detach().contiguous().numpy().copy()
    return meta, arrays, digest


def convert(policy: str | Path, out: str | Path | None = None, force: bool = False) -> str:
    """Convert; returns the line to print. ValueError (one line) on any problem."""
    from rlpilot.autopilot.policy_file import SUFFIX, content_hash, load_policy, write_policy_file

    src = Path(policy)
    dst = Path(out) if out is not None else src.with_suffix(SUFFIX)
    if dst.suffix != SUFFIX:
        raise ValueError(f"expected --out to name a {SUFFIX} policy file, got {str(dst)!r}")
    if dst.exists() and not force:
        raise ValueError(f"{dst}: exists; not overwritten (pass --force)")
    meta, arrays, digest = read_pt(src)
    actual = content_hash(meta, arrays)
    if actual != digest:
        raise ValueError(f"{src}: content hash mismatch: file says {digest[:12]}, content is {actual[:12]}; "
                         "not converted")
    written = write_policy_file(dst, meta, arrays)
    try:
        pol = load_policy(dst)  # what was written flies
    except ValueError:
        dst.unlink()
        raise
    same = "the same as" if written == digest == pol.sha256 else "NOT the same as"
    return f"wrote {dst}: sha256 {pol.sha256[:12]}, {same} {src}'s"
