"""``python -m fmucheck PATH.fmu ...``: the checker without the project's build (``--all``
checks ./fmus)."""
import sys

from .cli import main

sys.exit(main())
