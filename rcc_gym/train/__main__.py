"""``python -m rcc_gym.train``: see :mod:`rcc_gym.train.cli`."""

import sys

from rcc_gym.train.cli import main

if __name__ == "__main__":
    sys.exit(main())
