"""``python -m armgen.derive``: see ``pipeline.main``."""

import sys

from .pipeline import main

sys.exit(main())
