"""Add precision bonuses to the rewards stored in a run's replay buffer, so that the run can
go on (``rlpilot train --resume --env-kwargs reward=...``) under a reward that has them.

    python tools/relabel_buffer.py RUN_DIR --add inside@0.01:0.3 [--add ...]

Only ``inside@T:W`` (pitch error within T deg) and ``v_inside@T:W`` (airspeed error within T
m/s) can be added: both are functions of the stored next observations of the
``long_default`` layout (components ``err_scaled`` = e / err_scale_deg and ``v_err_scaled``
= e_V / v_err_scale_m_s, the layout's default scales). In the episodes with sensor noise
the stored error is the measured one, not the truth the live reward uses (a difference of
the noise's size, σ 0.02°). Used for the longitudinal "v7" experiment (docs/training.md,
"Runs"); it rewrites ``RUN_DIR/replay_buffer.pkl`` in place (copy the run first).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path

import numpy as np


def parse_bonus(text: str) -> tuple[str, float, float]:
    try:
        head, weight = text.split(":")
        block, thr = head.split("@")
        if block not in ("inside", "v_inside"):
            raise ValueError
        return block, float(thr), float(weight)
    except ValueError:
        raise SystemExit(f"relabel_buffer: expected inside@T:W or v_inside@T:W, got {text!r}") from None


def relabel(run_dir: Path, bonuses: list[tuple[str, float, float]]) -> dict[str, float]:
    """Add each bonus to the buffer's rewards; returns the share of transitions each pays."""
    from rlpilot.autopilot.observation import LongObservationSpec

    cfg = json.loads((run_dir / "config.json").read_text())
    if cfg.get("model") != "longitudinal" or "observation" in (cfg["train"].get("env_kwargs") or {}):
        raise SystemExit("relabel_buffer: expected a longitudinal run on the default observation, got "
                         f"model {cfg.get('model')!r}, env_kwargs {cfg['train'].get('env_kwargs')!r}")
    obs = LongObservationSpec()  # the long_default layout the run trained on
    scale = {"inside": (obs.names.index("err_scaled"), obs.err_scale_deg),
             "v_inside": (obs.names.index("v_err_scaled"), obs.v_err_scale_m_s)}
    path = run_dir / "replay_buffer.pkl"
    with path.open("rb") as f:
        buf = pickle.load(f)
    n = buf.buffer_size if buf.full else buf.pos
    shares = {}
    for block, thr, w in bonuses:
        col, s = scale[block]
        inside = np.abs(buf.next_observations[:n][..., col] * s) < thr
        buf.rewards[:n] += (w * inside).astype(buf.rewards.dtype)
        shares[f"{block}@{thr:g}:{w:g}"] = float(inside.mean())
    with path.open("wb") as f:
        pickle.dump(buf, f)
    return shares


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--add", action="append", required=True, metavar="BLOCK@T:W")
    args = ap.parse_args(argv)
    if not (args.run_dir / "replay_buffer.pkl").is_file():
        raise SystemExit(f"relabel_buffer: expected a run dir with replay_buffer.pkl, got {str(args.run_dir)!r}")
    for k, v in relabel(args.run_dir, [parse_bonus(t) for t in args.add]).items():
        print(f"{k}: paid on {100 * v:.2f} % of the stored transitions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
