"""``python -m train.plot``: :mod:`rcc_gym.train.plot`, from the repository root."""

from rcc_gym.train.plot import main

if __name__ == "__main__":
    raise SystemExit(main())
