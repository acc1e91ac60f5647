"""A local Ray instance (2 CPUs) for the tests of this folder, shut down after each module.

The tests that need Ray skip, naming the reason, only where Ray is not installed
(`make test` installs the ``rcc_gym[ray]`` extra, so they run there).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    """A new local ``ray.init(num_cpus=2)`` (on 127.0.0.1) per test module that asks for it, shut down after it."""
    from rcc_gym.distributed import connect

    ray, _ = connect(None, num_cpus=2)
    try:
        yield ray
    finally:
        ray.shutdown()
