"""A local Ray instance for the tests of this folder (2 CPUs), shut down after them.

The tests that need Ray skip, naming the reason, only where Ray is not installed
(`make test` installs the ``rcc_gym[ray]`` extra, so they run there).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="session")
def local_ray() -> Iterator[Any]:
    """``ray.init(num_cpus=2)`` once per test process, one BLAS thread per worker; ``ray.shutdown()`` at the end."""
    import ray

    from rcc_gym.train.rllib import ONE_THREAD

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": ONE_THREAD})
    try:
        yield ray
    finally:
        ray.shutdown()
