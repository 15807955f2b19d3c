"""armgen's test suite (a package so that ``tests.helpers`` is importable). The independent references it shares
with ``bench/`` are ``armgen.testing.references``."""
