"""``python -m sb3_hacl.cli``: the ``sb3-hacl`` command."""

import sys

from sb3_hacl.cli import main

sys.exit(main())
