"""armgen benchmarks: ``make bench`` (``python -m bench``).

Times armgen's generated functions against references that do the same work:

- a CasADi SX graph of the same DH chain, code-generated to C and compiled
  with the same flags as armgen's math (``runtime/core/build.py`` ``MATH_FLAGS``),
  timed in one C harness with no Python in the loop;
- Pinocchio, through its Python binding and (optionally, cached) its C++
  headers;
- armgen's own batch entry points, and a table of compiler flags.

Which functions are timed is a list (``bench.functions.FUNCTIONS``): a
function is benchmarked when the robot's generated manifest has it. Nothing
here is part of the unit tests. See ``bench/README.md``.
"""

import os
from pathlib import Path

# Everything timed here runs on one core. numpy's OpenBLAS would otherwise start a worker per
# core that spin-waits after each (tiny) matrix product and, on a 2-core machine, competes with
# the timed loop (3 % of the simulation benchmark's samples were its thread server). Set before
# numpy is first imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

BENCH_DIR = Path(__file__).resolve().parent
ROOT = BENCH_DIR.parent
CACHE_DIR = BENCH_DIR / ".cache"
RESULTS_DIR = BENCH_DIR / "results"
