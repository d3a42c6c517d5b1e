"""Tests of planecal.report (a package, so that its conftest.py does not clash with tests/conftest.py)."""
