"""``python -m sphflow.study sweep STUDY.toml`` (the same as ``sphflow sweep``)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
