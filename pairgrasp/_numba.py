"""numba set-up shared by the compiled kernels: a threading layer that exists everywhere."""
from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    # 'workqueue' ships with numba itself; the default search tries TBB first and warns when the
    # installed TBB is too old.
    numba.config.THREADING_LAYER = "workqueue"

__all__ = ["numba"]
