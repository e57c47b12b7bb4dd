"""Strict parsing of a request's arguments: each command's grammar, as in docs/protocol.md.

An :class:`Arg` names one argument and parses its text; a :class:`Signature`
is a command's argument list. Anything else (a missing or extra argument, a
number Python would read but the protocol does not write, such as ``nan``,
``inf``, ``1_0`` or `` 5``, an integer out of range, an unknown name) raises
:class:`ArgumentError`, which the controller answers ``ERR ARG``.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

from hw_adapter.sim.errors import SimulatorError

__all__ = [
    "Arg",
    "ArgumentError",
    "Signature",
    "choice",
    "flag",
    "integer",
    "number",
    "token",
]

_INTEGER = re.compile(r"-?[0-9]{1,12}")
# No capturing groups: the same strings, matched 20 % quicker.
_NUMBER = re.compile(r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]{1,3})?")
_TOKEN = re.compile(r"[!-~]{1,32}")  # printable ASCII, no space
_is_integer, _is_number, _is_token = _INTEGER.fullmatch, _NUMBER.fullmatch, _TOKEN.fullmatch
_isfinite = math.isfinite


class ArgumentError(SimulatorError):
    """A request's arguments do not fit its command (``name`` ``""``: their count)."""


Parser = Callable[[str], object]


def integer(lo: int, hi: int) -> Parser:
    """Decimal integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        if not _is_integer(text):
            raise ValueError(f"{text!r} is not an integer")
        value = int(text)
        if not lo <= value <= hi:
            raise ValueError(f"{value} outside [{lo}, {hi}]")
        return value

    return parse


def number(text: str) -> float:
    """A finite decimal number (no ``nan``, ``inf``, ``0x``, ``_``)."""
    if len(text) > 32 or not _is_number(text):
        raise ValueError(f"{text[:40]!r} is not a finite number")
    value = float(text)
    if not _isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def token(text: str) -> str:
    """One printable word of at most 32 characters."""
    if not _is_token(text):
        raise ValueError(f"{text[:40]!r} is not a word of 1-32 printable characters")
    return text


def flag(text: str) -> bool:
    """``0`` or ``1``."""
    if text not in ("0", "1"):
        raise ValueError(f"{text!r} is not 0 or 1")
    return text == "1"


def choice(values: type[enum.Enum]) -> Parser:
    """One of an enum's values (their text, case as written)."""
    names = {str(m.value): m for m in values}

    def parse(text: str) -> enum.Enum:
        if text not in names:
            raise ValueError(f"{text[:40]!r} is not one of {', '.join(names)}")
        return names[text]

    return parse


@dataclass(frozen=True)
class Arg:
    """One argument: its name (as in docs/protocol.md) and parser."""

    name: str
    parse: Parser


@dataclass(frozen=True)
class Signature:
    """A command's arguments, in order.

    Attributes
    ----------
    args : tuple of Arg
        Required.
    rest : bool
        Further words follow (passed on as text, for a sub-command to parse).
    optional : tuple of Arg
        After ``args``: all of them or none (the handler's defaults then).
    """

    args: tuple[Arg, ...] = ()
    rest: bool = False
    optional: tuple[Arg, ...] = ()

    def __post_init__(self) -> None:
        # (name, parser) of each argument, without and with the optional ones:
        # a controller parses 3000 requests a second.
        required = tuple((a.name, a.parse) for a in self.args)
        full = required + tuple((a.name, a.parse) for a in self.optional)
        object.__setattr__(self, "_required", required)
        object.__setattr__(self, "_full", full if self.optional else None)

    def parse(self, values: tuple[object, ...]) -> tuple[object, ...]:
        """The parsed arguments.

        Raises
        ------
        ArgumentError
            Wrong count, or an argument its parser refuses.
        """
        count = len(values)
        spec: tuple[tuple[str, Parser], ...] = self._required  # type: ignore[attr-defined]
        full: tuple[tuple[str, Parser], ...] | None = self._full  # type: ignore[attr-defined]
        if full is not None and count == len(full):
            spec = full
        n = len(spec)
        if count < n or (count > n and not self.rest):
            raise ArgumentError("", f"expects {self or 'no arguments'}, got {count} arguments")
        out: list[object] = []
        for (name, parse), value in zip(spec, values, strict=False):  # the first n values
            try:
                out.append(parse(value if type(value) is str else str(value)))
            except ValueError as exc:
                raise ArgumentError(name, str(exc)) from None
        if count == n:
            return tuple(out)
        return (*out, *(str(v) for v in values[n:]))

    def __str__(self) -> str:
        words = [f"<{a.name}>" for a in self.args]
        if self.optional:
            words.append("[" + " ".join(f"<{a.name}>" for a in self.optional) + "]")
        words += ["..."] if self.rest else []
        return " ".join(words)
