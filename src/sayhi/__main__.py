"""``python -m sayhi``: the same as the ``sayhi`` command."""

import sys

from sayhi.cli import main

sys.exit(main())
