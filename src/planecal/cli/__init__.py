"""Command-line interface (``planecal``)."""

from .._perf import tune_allocator as _tune_allocator

# The command line owns its process: keep large numpy temporaries on the heap (planecal._perf;
# a factor 2-5 on the bundle adjustment). The library itself leaves the allocator alone.
_tune_allocator()
