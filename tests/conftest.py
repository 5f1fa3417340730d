# SPDX-License-Identifier: Apache-2.0
import os

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING
# reuse one kernel cache across the whole suite (and across CI runs when the folder is cached)
if os.environ.get("NEWTON_NONLOCAL_KERNEL_CACHE"):
    wp.config.kernel_cache_dir = os.environ["NEWTON_NONLOCAL_KERNEL_CACHE"]


def devices():
    out = ["cpu"]
    if wp.get_cuda_device_count() > 0:
        out.append("cuda:0")
    return out


@pytest.fixture(params=devices())
def device(request):
    return request.param
