"""The package version, in the lowest layer: the MCAP writer stamps it into every log without importing
the package's public API (dct/__init__ re-exports it)."""

__version__ = "0.1.0"
