"""Compare two results trees (``results.json`` of ``qpik reproduce``, or any experiment's JSON).

    python scripts/compare_results.py A.json B.json [--rtol 1e-9]

Walks both trees and prints every numeric leaf that differs by more than ``rtol`` relative
(and ``1e-12`` absolute), every string that differs, and every key or list length present on
one side only. Keys naming timings or the machine (``time``, ``wall``, ``µs``, ``seconds``,
``date``, ``host``, ``machine``, ``platform``, ``python``, ``version``, …) are skipped: they
change from run to run. Exit code 0 when nothing differs, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

SKIP = (
    "time", "wall", "µs", "_us", "seconds", "timestamp", "date", "host", "machine", "platform",
    "python", "version", "step_time", "step_median", "started",
)  # fmt: skip


def differences(a: Any, b: Any, rtol: float, path: str = "") -> list[tuple[str, Any, Any]]:
    """``(path, a, b)`` for every leaf where ``a`` and ``b`` differ (module doc)."""
    out: list[tuple[str, Any, Any]] = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if any(s in k.lower() for s in SKIP):
                continue
            if k not in a or k not in b:
                out.append((f"{path}/{k}", k in a, k in b))
            else:
                out += differences(a[k], b[k], rtol, f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [(path, f"length {len(a)}", f"length {len(b)}")]
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, rtol, f"{path}[{i}]")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if not (math.isnan(a) and math.isnan(b)) and not math.isclose(
            a, b, rel_tol=rtol, abs_tol=1e-12
        ):
            out.append((path, a, b))
    elif a != b:
        out.append((path, a, b))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--rtol", type=float, default=1e-9)
    args = parser.parse_args(argv)
    with open(args.a) as fa, open(args.b) as fb:
        diff = differences(json.load(fa), json.load(fb), args.rtol)
    for path, x, y in diff:
        print(f"{path}: {str(x)[:80]!s} | {str(y)[:80]!s}")
    print(f"{len(diff)} differences")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
