"""Command-line values checked by the parser, so a bad one is a parser error, not a run that fails later.

- ``KEY=VALUE`` overrides of a frozen dataclass's fields (``--box-filter``, ``--pid-gain``): the value
  is converted to the field's type (a bool takes 1/0, true/false, yes/no, on/off), the key must be a
  field (else the error lists them), and the dataclass's own checks run on the value alone.
- ``bounded_float``: a number within a range (``--min-altitude``, ``--camera-pitch``, ...).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Iterable
from typing import Any

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_setting(cls: type, text: str, label: str) -> tuple[str, object]:
    """One ``KEY=VALUE`` for a field of ``cls``; ``label`` names the settings in errors."""
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    fields = {f.name for f in dataclasses.fields(cls)}
    if not sep or key not in fields:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with KEY one of {', '.join(sorted(fields))}; got {text!r}")
    kind = type(getattr(cls(), key))
    try:
        if kind is bool:
            word = raw.strip().lower()
            if word not in _TRUE + _FALSE:
                raise ValueError(raw)
            value: object = word in _TRUE
        else:
            value = kind(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{label} {key} takes a {kind.__name__}, got {raw!r}") from None
    try:
        cls(**{key: value})
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return key, value


def setting_parser(cls: type, label: str) -> Callable[[str], tuple[str, object]]:
    """An argparse ``type=`` for ``KEY=VALUE`` settings of ``cls``."""

    def parse(text: str) -> tuple[str, object]:
        return parse_setting(cls, text, label)

    parse.__name__ = f"{label.replace(' ', '_')}_setting"  # argparse names the type in its errors
    return parse


def apply_settings(cls: type, settings: Iterable[tuple[str, object]], **base: Any) -> Any:
    """``cls(**base)`` with the settings applied over it (later ones win)."""
    return cls(**{**base, **dict(settings)})


def bounded_float(label: str, low: float, high: float = math.inf, *, low_open: bool = False,
                  high_open: bool = False, unit: str = "a number") -> Callable[[str], float]:
    """An argparse ``type=``: a finite float within [low, high] (``low_open`` / ``high_open``: the
    end excluded); ``label`` and ``unit`` name it in the errors."""
    lo, hi = "(" if low_open else "[", ")" if high_open or high == math.inf else "]"
    span = f"{lo}{low:g}, {high:g}{hi}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{label}: expected {unit}, got {text!r}") from None
        inside = (value > low if low_open else value >= low) and (value < high if high_open else value <= high)
        if not (math.isfinite(value) and inside):
            raise argparse.ArgumentTypeError(f"{label} must be finite and within {span}, got {text}")
        return value

    parse.__name__ = label.replace(" ", "_")  # argparse names the type in its errors
    return parse
