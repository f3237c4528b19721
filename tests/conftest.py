"""Shared test fixtures."""

from __future__ import annotations

import os

import numba
import pytest
from hypothesis import settings

from rigidsph.solver import threadpool

# property tests draw the same examples on every run, so that CI is reproducible;
# HYPOTHESIS_PROFILE=explore draws new ones (and more) to look for counterexamples
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=400)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

# the threads as a run sets them up (the OpenMP layer, the wait policy), before any test
# starts them with a kernel of its own: importing the package configures nothing
threadpool.start()


@pytest.fixture(scope="module")
def one_numba_thread():
    """One Numba thread for a test module, restored afterwards. The test problems are small:
    a parallel launch costs more than the work, and on a loaded 2-core machine a second
    thread made suites ~3× slower. Determinism across thread counts is tested explicitly
    (test_operators.py::test_threads_give_identical_results, test_end_to_end.py)."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)
