"""``python -m sb3_hacl_bench.montezuma``."""

from sb3_hacl_bench.montezuma.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
