"""Reproduce Tables 5-8 and Figures 2-6 of Boscariol & Richiedei (2020) into results/.

Configuration below; the study itself is :func:`jaxenergy.paper.reproduce` (the same as
``jaxenergy reproduce --out results``).
"""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

from jaxenergy.cli import Progress  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.optimizer import OptimizerOptions, enable_compilation_cache  # noqa: E402
from jaxenergy.paper import OBJECTIVE_NAMES, PROFILE_ROWS, TEST_CASES, reproduce, row_count  # noqa: E402

OUT = "results"
CASES = TEST_CASES                 # paper-tc1, paper-tc2
OBJECTIVES = OBJECTIVE_NAMES       # energy (Eq. 8), manipulability (Eq. 10)
PROFILES = PROFILE_ROWS            # constant, linear, trapezoidal, poly3, poly5
OPTIMIZER = OptimizerOptions()     # defaults: see jaxenergy.optimizer.OptimizerOptions
ENERGY = EnergyOptions()           # the paper's model: per-motor positive power, no regeneration

if __name__ == "__main__":
    enable_compilation_cache()
    result = reproduce(OUT, CASES, OBJECTIVES, PROFILES, opt=OPTIMIZER, options=ENERGY,
                       progress=Progress(row_count(CASES, OBJECTIVES, PROFILES)))
    print(f"{len(result['rows'])} table rows, {result['timing']['total_s']:.1f} s -> {OUT}/results.md")
