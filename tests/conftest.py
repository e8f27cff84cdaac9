"""Shared fixtures: every device Warp sees (CPU always; CUDA too where a GPU is present); the
property tests' examples fixed."""

import pytest
import warp as wp
from hypothesis import settings

# Property tests draw the same examples on every run (no random seed, no example database).
settings.register_profile("deterministic", derandomize=True, database=None)
settings.load_profile("deterministic")

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines
wp.init()

DEVICES = ["cpu"] + [str(d) for d in wp.get_cuda_devices()]


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
