"""The runtime imports on every OS: no POSIX-only module at import time, the cache folder from platformdirs."""

from __future__ import annotations

import subprocess
import textwrap

from tests.helpers import PYTHON


def test_the_runtime_imports_without_fcntl() -> None:
    """fcntl (POSIX only) is imported where a lock is taken, not at import: with it unavailable, as on
    Windows, `import armgen.runtime` and its cache path still work."""
    code = textwrap.dedent("""
        import sys
        sys.modules["fcntl"] = None  # `import fcntl` now raises ImportError, as on Windows
        import armgen.runtime
        from armgen.runtime.core import build
        print(build.cache_root())
    """)
    proc = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                          env={"PATH": "/usr/bin:/bin", "HOME": "/tmp/armgen-home", "XDG_CACHE_HOME": "/tmp/xdg"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "/tmp/xdg/armgen"
