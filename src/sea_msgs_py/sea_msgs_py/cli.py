"""Shared command-line helpers: one-line errors, plain-text help, ``key=value`` parsing.

Every command of the bench builds its parser with :class:`ArgumentParser`: a
usage error is one line on stderr with exit status 2 (and nothing is written),
and the help is plain text (:func:`plain_text` drops the reStructuredText
markup of the module docstrings it is taken from).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from typing import NoReturn

import yaml


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def one_line(text: object) -> str:
    """``text`` with its line breaks folded into spaces (messages for a one-line stderr)."""
    return ' '.join(str(text).split())


_ROLE = re.compile(r':(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc):`~?([^`]+)`')


def plain_text(text: str) -> str:
    """``text`` without reStructuredText markup, for ``--help``.

    ````name```` becomes ``name``, ``:func:`~pkg.mod.f``` becomes ``f`` (the
    shown name), and a section underline (``--------``) is dropped with its
    heading's colon added.
    """
    text = _ROLE.sub(lambda m: m.group(1).rsplit('.', 1)[-1] if m.group(0).count('~')
                     else m.group(1), text)
    text = text.replace('``', '')
    lines = text.splitlines()
    out: list[str] = []
    for line in lines:
        if out and line.strip() and set(line.strip()) <= {'-', '='} and out[-1].strip():
            out[-1] = out[-1].rstrip() + ':'
            continue
        out.append(line)
    return '\n'.join(out).strip('\n')


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with a one-line error and plain-text help.

    ``description`` and ``epilog`` are passed through :func:`plain_text` and shown
    as written (``RawDescriptionHelpFormatter``), so a module docstring can be the
    help.  A usage error prints ``error: <message> (see <prog> --help)`` and exits
    with status 2.
    """

    def __init__(self, *args, description: str | None = None, epilog: str | None = None,
                 **kwargs) -> None:
        kwargs.setdefault('formatter_class', argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, description=plain_text(description) if description else None,
                         epilog=plain_text(epilog) if epilog else None, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'error: {one_line(message)} (see {self.prog} --help)\n')


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'expected a finite number, got {text!r}')
    return value


def positive_float(text: str) -> float:
    """argparse ``type``: a finite number > 0."""
    value = _number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def non_negative_float(text: str) -> float:
    """argparse ``type``: a finite number >= 0."""
    value = _number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def positive_int(text: str) -> int:
    """argparse ``type``: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {text}')
    return value


def parse_assignments(items: list[str] | None, what: str) -> dict[str, object]:
    """``['a=1', 'b.c=x']`` -> ``{'a': 1, 'b.c': 'x'}`` (values parsed as YAML scalars)."""
    out: dict[str, object] = {}
    for item in items or []:
        if '=' not in item:
            raise CliError(f'{what} {item!r}: expected KEY=VALUE')
        key, text = item.split('=', 1)
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            out[key.strip()] = text
    return out


def fail(message: str, status: int = 2) -> int:
    """Print ``error: message`` (one line) on stderr and return ``status``."""
    print(f'error: {one_line(message)}', file=sys.stderr, flush=True)
    return status
