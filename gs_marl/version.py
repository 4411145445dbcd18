"""The package version (one place: the rows, the certificates and ``gs-marl --version`` read it)."""

__version__ = "0.1.0"
