"""Regenerate the README "Results" section (and optionally docs/results.md) from results.json.

Usage::

    python scripts/update_readme_results.py [--results results/results.json] [--readme README.md]
    python scripts/update_readme_results.py --docs      # rewrite docs/results.md from the schema

Only the text between ``<!-- results:start -->`` and ``<!-- results:end -->`` is replaced; the
rest of the README is left as it is (qpik.sim.report.update_readme).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qpik.sim import report, results_json

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Command line (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default=str(ROOT / "results" / "results.json"))
    parser.add_argument("--readme", default=str(ROOT / "README.md"))
    parser.add_argument("--docs", action="store_true", help="rewrite docs/results.md instead")
    args = parser.parse_args(argv)
    if args.docs:
        path = ROOT / "docs" / "results.md"
        path.write_text(results_json.results_keys_markdown())
        print(f"wrote {path}")
        return 0
    changed = report.update_readme(args.readme, results_json.load_results(args.results))
    print(f"{args.readme}: {'updated' if changed else 'already current'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
