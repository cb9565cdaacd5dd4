"""Print a Monte-Carlo JSON's tables in markdown (the tables of docs/montecarlo.md).

Usage::

    python tools/render_montecarlo.py docs/montecarlo/montecarlo_pitch.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from rlpilot import models

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    doc = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    sys.stdout.write(models.get(doc.get("model", "pitch")).evaluation.monte_carlo_markdown(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
