"""Command-line argument types shared by the ``armgen`` subcommands (argparse ``type=``): a bad value is
argparse's one-line usage error naming the option."""

from __future__ import annotations

import argparse
import math

__all__ = ["positive", "whole_number"]


def positive(text: str) -> float:
    """A finite number > 0."""
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def whole_number(text: str) -> int:
    """A whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value
