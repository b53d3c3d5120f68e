import os

import pytest

# Several test processes share the cores (pytest -n, the subprocess tests): OpenMP threads that spin
# while they wait for a descheduled sibling make every parallel region of a numba kernel wait for a
# time slice (a 3x slower run beside one busy core).  Passive waiting costs ~10 % on an idle machine and
# keeps the suite's time proportional to its work.  Set before numba's thread pool starts, inherited by
# the subprocesses the tests start; an explicit setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")



def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")
    parser.addoption("--rungpu", action="store_true", default=False, help="run tests marked gpu (needs CUDA)")


def pytest_collection_modifyitems(config, items):
    skip_slow = pytest.mark.skip(reason="slow: give --runslow")
    skip_gpu = pytest.mark.skip(reason="needs a CUDA GPU: give --rungpu")
    for item in items:
        if "slow" in item.keywords and not config.getoption("--runslow"):
            item.add_marker(skip_slow)
        if "gpu" in item.keywords and not config.getoption("--rungpu"):
            item.add_marker(skip_gpu)
