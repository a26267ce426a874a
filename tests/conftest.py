import os

# Ray raises its workers' niceness by 15 over their driver's (RAY_worker_niceness): beside training units on
# a shared CPU they starve and the suite takes about three times as long. Keep them at the suite's priority.
os.environ.setdefault("RAY_worker_niceness", "0")

# MuJoCo picks its GL backend when it is first imported: choose it (EGL on a GPU, OSMesa on the
# CPU) before any test module imports mujoco directly.
import ist.render  # noqa: E402, F401

import pytest
import torch


@pytest.fixture
def one_thread():
    """Small networks run fastest on one thread, and neighbours on a shared CPU cannot stall it."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
