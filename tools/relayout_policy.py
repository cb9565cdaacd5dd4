"""The same longitudinal actor fed another observation layout: an ablation, not a policy.

    python tools/relayout_policy.py IN.safetensors --layout long_rel|long_est|long_default --out OUT.safetensors
        [--dist-tau-s S] [--thrust-tau-s S]

Writes a copy of the longitudinal policy file ``IN.safetensors`` whose meta names another layout of
the same width (``long_default``, ``long_rel``, ``long_est``: the same nine values but the
elevator and throttle terms, measured from the nominal trim at the goals or from the
estimated trim of the aircraft being flown), with the estimators' time constants (default:
the source's, else the layout's); the weights are unchanged. ``rlpilot eval --model longitudinal -c
OUT.safetensors`` then shows what the new observation alone does for a network trained on the old
one (docs/training.md, "The estimated-trim observation"). The meta says so: its
``relayout`` block names the source file's hash and layout, and ``bar`` is dropped (the
figures recorded at training were the old layout's).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def relayout(src: Path, layout: str, out: Path, dist_tau_s: float | None = None,
             thrust_tau_s: float | None = None) -> str:
    from rlpilot.autopilot.observation import LongObservationSpec
    from rlpilot.autopilot.policy_file import load_long_policy, save_policy

    pol = load_long_policy(src)
    old = LongObservationSpec.from_dict(pol.meta["observation"])
    keep = {k: v for k, v in old.to_dict().items() if k not in ("layout", "model", "axial_model")}
    keep.update({k: v for k, v in (("dist_tau_s", dist_tau_s), ("thrust_tau_s", thrust_tau_s)) if v is not None})
    new = LongObservationSpec(layout, **keep)
    if new.size != old.size:
        raise ValueError(f"expected a layout of {old.size} values like {old.layout}, got {layout} ({new.size})")
    meta = {k: v for k, v in pol.meta.items() if k not in ("layers", "output", "bar")}
    meta["observation"] = new.to_dict()
    meta["relayout"] = {"from_sha256": pol.sha256, "from_layout": old.layout}
    return save_policy(out, pol.weights, pol.activations, pol.output, meta)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path)
    ap.add_argument("--layout", required=True, help="the layout to feed (long_default, long_rel, long_est)")
    ap.add_argument("--dist-tau-s", type=float, default=None, help="the moment observer's time constant")
    ap.add_argument("--thrust-tau-s", type=float, default=None, help="the thrust observer's time constant")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        digest = relayout(args.policy, args.layout, args.out, args.dist_tau_s, args.thrust_tau_s)
    except (ValueError, OSError) as exc:
        print(f"relayout_policy: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({args.layout}, sha256 {digest[:12]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
