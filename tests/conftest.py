import os

import numba
import numpy as np
import pytest

# The suite runs in two pytest-xdist workers (pyproject's addopts: `-n 2`), one per core. A test's
# engine then runs on one thread: two workers of two engine threads each on two cores ran the
# engine and bench tests at half the speed of one thread each (docs/times.md). Tests that need
# both threads ask for them (`two_threads`); code that sets its own thread count (the speed
# profiles) still can, the pool keeps all the cores' threads.
# BLAS alike (the calibrators' Gaussian processes): one thread in the worker and in the processes
# it starts. NUMBA_NUM_THREADS is left alone: numba rereads it at each compilation and refuses a
# change once its threads run.
ONE_ENGINE_THREAD = bool(os.environ.get("PYTEST_XDIST_WORKER"))
if ONE_ENGINE_THREAD:
    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


@pytest.fixture(autouse=True)
def _engine_threads():
    if ONE_ENGINE_THREAD:
        numba.set_num_threads(1)
    yield


@pytest.fixture
def two_threads():
    """Both engine threads for this test, whatever the worker layout; fails where the machine has
    fewer than two (a test of thread independence must not pass on one thread)."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.fail("this test needs two engine threads; NUMBA_NUM_THREADS is "
                    f"{numba.config.NUMBA_NUM_THREADS}")
    numba.set_num_threads(2)
    yield 2


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
