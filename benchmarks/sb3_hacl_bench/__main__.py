"""``python -m sb3_hacl_bench ...`` is ``sb3-hacl bench ...``."""

import sys

from sb3_hacl.cli import main

sys.exit(main(["bench", *sys.argv[1:]]))
