"""``python -m train``: :mod:`rcc_gym.train.cli`, from the repository root."""

import sys

from rcc_gym.train.cli import main

if __name__ == "__main__":
    sys.exit(main())
