"""armgen's test suite. A package so that ``tests.references`` is importable from the repository root
(the benchmarks under ``bench/`` reuse its independent reference implementations)."""
