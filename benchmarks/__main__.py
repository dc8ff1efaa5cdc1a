"""``python -m benchmarks``: every figure of ``make bench``."""

from benchmarks.bench import main

main()
