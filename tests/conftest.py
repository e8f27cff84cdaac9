"""Shared fixtures: every device Warp sees (CPU always; CUDA too where a GPU is present)."""

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines
wp.init()

DEVICES = ["cpu"] + [str(d) for d in wp.get_cuda_devices()]


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
