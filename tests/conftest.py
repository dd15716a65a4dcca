"""Test-wide settings."""

from hypothesis import settings

# No per-example deadline: how long one example takes is the shared machine's business (a
# topology example measured 280 ms against hypothesis' default 200 ms on a fresh clone),
# and speed targets live in benchmarks/, not in tests.
settings.register_profile("springmesh", deadline=None)
settings.load_profile("springmesh")
