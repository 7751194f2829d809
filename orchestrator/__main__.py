import sys

from .cli import main

# A normal exit: the FMUs' own teardown (components/fmi/teardown.py) makes it safe, and the
# FMU extraction folders are removed on the way out.
sys.exit(main())
