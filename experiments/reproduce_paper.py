"""Reproduce Tables 5-8 and Figures 2-6 of Boscariol & Richiedei (2020) into an output folder.

Configuration below; the study itself is :func:`jaxenergy.paper.reproduce` (the same as
``jaxenergy reproduce --out DIR``). Usage::

    python experiments/reproduce_paper.py [--out DIR] [--cases paper-tc1,...] [--profiles constant,...]
"""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.errors import JaxEnergyError  # noqa: E402
from jaxenergy.optimizer import OptimizerOptions  # noqa: E402
from jaxenergy.paper import OBJECTIVE_NAMES, PROFILE_ROWS, TEST_CASES  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
OUT = "results"
CASES = TEST_CASES                 # paper-tc1, paper-tc2
OBJECTIVES = OBJECTIVE_NAMES       # energy (Eq. 8), manipulability (Eq. 10)
PROFILES = PROFILE_ROWS            # constant, linear, trapezoidal, poly3, poly5
OPTIMIZER = OptimizerOptions()     # defaults: see jaxenergy.optimizer.OptimizerOptions
ENERGY = EnergyOptions()           # the paper's model: per-motor positive power, no regeneration


def _subset(text, allowed, what):
    names = tuple(x.strip() for x in text.split(","))
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise JaxEnergyError(f"{what} {text!r}: expected a comma-separated subset of {', '.join(allowed)}")
    return names


def parser():
    p = study.StudyParser(prog="reproduce_paper.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=OUT, help=f"output folder (default {OUT})")
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated test cases (default both)")
    p.add_argument("--objectives", default=",".join(OBJECTIVES), help="comma-separated objectives (default both)")
    p.add_argument("--profiles", default=",".join(PROFILES), help="comma-separated profile rows (default all five)")
    return p


def check(args):
    args.cases = _subset(args.cases, CASES, "--cases")
    args.objectives = _subset(args.objectives, OBJECTIVES, "--objectives")
    args.profiles = _subset(args.profiles, PROFILES, "--profiles")


def work(args):
    from jaxenergy.cli import Progress
    from jaxenergy.paper import reproduce, row_count

    result = reproduce(args.out, args.cases, args.objectives, args.profiles, opt=OPTIMIZER, options=ENERGY,
                       progress=Progress(row_count(args.cases, args.objectives, args.profiles)))
    print(f"{len(result['rows'])} table rows, {result['timing']['total_s']:.1f} s -> {args.out}/results.md")
    return 0


def main(argv=None):
    return study.run(parser(), argv, work, check)


if __name__ == "__main__":
    sys.exit(main())
