"""vproto's version: a leaf module, so that any layer can name the version its outputs were written
with without importing the package's top level (``vproto/__init__.py``, which imports every layer)."""

__version__ = "0.1.0"  # as pyproject.toml's [project] version (tests/test_packaging.py checks the two agree)
