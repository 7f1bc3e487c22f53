"""CI: `make reproduce`'s results.json holds the paper's 20 optimised rows (and 4 baselines), each
re-simulated and verified, made by the installed package; prints one line per row."""

import json
import sys

path = sys.argv[1] if len(sys.argv) > 1 else "results/results.json"
with open(path) as f:
    data = json.load(f)
rows = data["rows"]
optimised = [r for r in rows if r["profile"] != "none"]
bad = []
for r in rows:
    v = r.get("verified") or {}
    mark = "ok" if v.get("ok") else "FAILED " + ",".join(v.get("failed", []) or ["not verified"])
    energy = "infeasible" if r.get("energy_J") is None else f"{r['energy_J']:.4f} J"
    print(f"{r['test_case']:9s} {r['objective']:12s} {r['profile']:12s} {energy:>12s}  verified: {mark}")
    if not v.get("ok"):
        bad.append(r)
print(f"{len(optimised)} optimised rows, {len(rows) - len(optimised)} baselines, {len(rows) - len(bad)} verified")
if len(optimised) != 20 or len(rows) != 24 or bad:
    sys.exit(f"expected 20 optimised rows and 4 baselines, all verified: {len(optimised)}, {len(rows)}, "
             f"{len(bad)} not verified")
