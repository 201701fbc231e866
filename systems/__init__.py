"""The controller's Drake systems and the compiled per-tick math they call.

`kernel_cache` is imported first, before any module with `numba.njit(cache=True)` functions:
it points numba's on-disk cache at a folder keyed by the kernels' sources, which must be set
when the decorators run (see systems/kernel_cache.py).
"""

from systems import kernel_cache  # noqa: F401  (first: sets numba.config.CACHE_DIR)
