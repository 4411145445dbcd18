"""Shared test setup."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")  # "human" rendering must not need a display
