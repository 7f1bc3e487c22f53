"""Print the README's reproduction table from a ``jaxenergy reproduce`` results file.

Usage: python scripts/readme_table.py [results/results.json]
"""

from __future__ import annotations

import json
import sys


def fmt(x, spec, suffix=""):
    return "-" if x is None else f"{x:{spec}}{suffix}"


def table(result: dict) -> str:
    lines = ["| test case, objective | profile | energy [J] | saving | manipulability index | verified |",
             "|---|---|---|---|---|---|"]
    seen = set()
    for r in result["rows"]:
        case = r["test_case"].replace("paper-", "")
        if r["profile"] == "none":
            if case in seen:
                continue
            seen.add(case)
            label, save = f"| {case} | nominal", "-"
        else:
            obj = "min energy" if r["objective"] == "energy" else "max manipulability"
            label = f"| {case}, {obj} | {r['profile']}"
            save = f"{r['saving_percent']:.2f} % ({fmt(r['paper']['saving_percent'], '.2f', ' %')})"
        v = r.get("verified")
        ver = "-" if v is None else ("yes" if v["ok"] else "**no**")
        lines.append(f"{label} | {r['energy_J']:.2f} ({fmt(r['paper']['energy_J'], '.1f')}) | {save} | "
                     f"{r['manipulability_index']:.4f} ({fmt(r['paper']['manipulability_index'], '.4f')}) | {ver} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = argv[0] if argv else "results/results.json"
    with open(path) as f:
        print(table(json.load(f)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
