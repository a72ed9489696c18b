"""Command-line argument types and a parser whose errors are one line.

Each type is an ``argparse`` ``type=`` callable: it turns the text into a
value or raises :class:`argparse.ArgumentTypeError` with what is wrong, and
:class:`Parser` prints that as one line, ``PROG: error: argument --NAME:
WHAT``, and exits 2 (argparse's own usage block is left to ``--help``).
"""

from __future__ import annotations

import argparse
import math
import re

from invpend.params import parse_number

__all__ = ["Parser", "finite_float", "nonneg_float", "nonneg_int", "positive_float", "positive_int", "output_path"]


def _number(text: str) -> float:
    try:
        value = parse_number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def nonneg_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _integer(text: str) -> int:
    if not re.fullmatch(r"\s*[-+]?[0-9]+\s*", text):  # int() alone would read "1_0" as 10
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(text)


def nonneg_int(text: str) -> int:
    """A whole number >= 0 (seeds)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (counts)."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def output_path(text: str) -> str:
    """A non-empty path text (whether it can be written is checked before the run, by the command)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a path, got an empty string")
    return text


class HelpFormatter(argparse.HelpFormatter):
    """Help that states each option's default (when it has one and its text does not say it already)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (action.option_strings and "default" not in text and action.default not in (None, False, [])
                and action.default is not argparse.SUPPRESS and action.nargs != 0):
            text += " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr, exit 2 (sub-parsers inherit it), and whose
    help states the defaults (:class:`HelpFormatter`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse's hook
        hint = f" (see {self.prog} --help)" if "the following arguments are required" in message else ""
        self.exit(2, f"{self.prog}: error: {message}{hint}\n")
