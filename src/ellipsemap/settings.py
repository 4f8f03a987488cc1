"""The kinds and ranges of the settings dataclasses' fields, checked where the settings are made.

A setting of the wrong kind (``sigma_a="0.3"`` from a caller, ``min_hits: 4.5`` in a YAML) or of an
impossible value (``init_sigma_v=1e200``, whose square overflows the filter; ``max_segments=-1``)
must stop the runtime at load with the setting's name, not fail on every scan or blind the map
once it runs. A field annotated ``float``, ``int``, ``bool`` or ``str`` (``| None`` allowing None)
is checked for its kind; a float field takes an int and stores it as a float, an int field takes
an integral number only. Every numeric field declares its range with :func:`setting` (an interval,
an order against another field, the keys of a mapping), which :func:`check_settings` enforces.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import operator
import re
from collections.abc import Mapping

import numpy as np


def _kind(annotation) -> tuple[str | None, bool]:
    """``(scalar kind or None, None allowed)`` of a field's annotation (a string when postponed,
    else the type itself)."""
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    parts = [p.strip() for p in text.split("|")]
    optional = "None" in parts
    parts = [p for p in parts if p != "None"]
    kind = parts[0] if len(parts) == 1 and parts[0] in ("float", "int", "bool", "str") else None
    return kind, optional


def _checked(kind: str, value):
    """``value`` as ``kind`` requires it, or None when it is of another kind."""
    if kind == "bool":
        return bool(value) if isinstance(value, (bool, np.bool_)) else None
    if kind == "str":
        return value if isinstance(value, str) else None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    if kind == "float":
        try:
            return float(value)
        except OverflowError:  # an int past any float
            return None
    if isinstance(value, numbers.Integral):
        return int(value)
    return int(value) if math.isfinite(value) and float(value).is_integer() else None


def check_kinds(settings, section: str) -> None:
    """Check (and normalise: an int in a float field becomes a float) every scalar field of the
    frozen dataclass ``settings``; a value of another kind is a ``ValueError`` naming
    ``section.field``."""
    for f in dataclasses.fields(settings):
        kind, optional = _kind(f.type)
        if kind is None:
            continue
        value = getattr(settings, f.name)
        if value is None and optional:
            continue
        checked = _checked(kind, value)
        if checked is None:
            what = {"float": "a number", "int": "a whole number", "bool": "true or false", "str": "a string"}
            raise ValueError(
                f"{section}.{f.name}={value!r} must be {what[kind]}{' or null' if optional else ''} "
                f"(conf/runtime/{section}.yaml, or the override of that name){_hint(kind, value)}"
            )
        object.__setattr__(settings, f.name, checked)


def _hint(kind: str, value) -> str:
    """What to write instead, for a number that arrived as text (YAML reads ``1e-3`` as a string:
    it wants ``1.0e-3``)."""
    if kind not in ("float", "int") or not isinstance(value, str):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return f": {value!r} is text; give the number itself (in YAML with a dot, 1.0e-3, not 1e-3)"


# --- ranges -------------------------------------------------------------------------------------

RANGE = "range"  # the metadata key of a field's Range
_INTERVAL = re.compile(r"^\s*([\[(])\s*([^,\s]+)\s*,\s*([^,\s]+)\s*([\])])\s*$")
_ORDER = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


@dataclasses.dataclass(frozen=True)
class Range:
    """The values a numeric setting may take (of a sequence: each item; of a mapping: each key's).

    ``interval`` is written as in mathematics, ``"(0, 1e3]"``: NaN is never in it and an infinity
    only where the interval closes on it (``"(0, inf]"``: .inf means something there). ``order``
    (``"> range_min"``) relates the value to another field of the same dataclass; ``increasing``
    asks a sequence's items to increase strictly; ``size`` fixes its length; ``keys`` gives a
    mapping's allowed keys, each with its own interval. ``note`` (a unit, what a bound guards)
    goes into the error."""

    interval: str | None = None
    note: str = ""
    order: str | None = None
    increasing: bool = False
    size: int | None = None
    keys: Mapping[str, str] | None = None

    def __post_init__(self):
        if (self.interval is None) == (self.keys is None):
            raise ValueError("a Range has an interval, or the intervals of its keys")
        for text in [self.interval] if self.keys is None else self.keys.values():
            _bounds(text)  # a typo in a declaration fails at import
        if self.order is not None:
            op, _, other = self.order.partition(" ")
            if op not in _ORDER or not other.isidentifier():
                raise ValueError(f"order {self.order!r}: an operator of {sorted(_ORDER)}, a space, a field")


def setting(
    interval: str | None = None, default=dataclasses.MISSING, *, default_factory=dataclasses.MISSING, **range_
):
    """A dataclass field with its :class:`Range` (``interval`` and the keyword arguments as Range's)."""
    return dataclasses.field(
        default=default, default_factory=default_factory, metadata={RANGE: Range(interval, **range_)}
    )


def _bounds(text: str) -> tuple[float, float, bool, bool]:
    """``(low, high, low open, high open)`` of an interval written ``"(0, 1e3]"``."""
    m = _INTERVAL.match(text)
    if m is None:
        raise ValueError(f"interval {text!r}: write it as (low, high], [low, high) etc.")
    lo, hi = float(m.group(2)), float(m.group(3))
    if not lo <= hi:
        raise ValueError(f"interval {text!r}: low > high")
    return lo, hi, m.group(1) == "(", m.group(4) == ")"


def _failed(text: str, label: str, x: float) -> str | None:
    """The comparison ``x`` fails in interval ``text`` (``"max_batch=0 >= 1"``), None inside it."""
    lo, hi, lo_open, hi_open = _bounds(text)
    below = ">" if lo_open else ">="
    above = "<" if hi_open else "<="
    if not _ORDER[below](x, lo):
        return f"{label}={x!r} {below} {_number(lo)}"
    if not _ORDER[above](x, hi):
        return f"{label}={x!r} {above} {_number(hi)}"
    return None


def _number(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


def _allowed(text: str, integral: bool) -> str:
    """How the error words the interval: ``0..4`` for whole numbers, else as written."""
    lo, hi, lo_open, hi_open = _bounds(text)
    if integral and math.isfinite(lo) and math.isfinite(hi):
        return f"{math.floor(lo) + lo_open:d}..{math.ceil(hi) - hi_open:d}"
    return f"{'(' if lo_open else '['}{_number(lo)}, {_number(hi)}{')' if hi_open else ']'}"


def _items(value, label: str):
    """``(label, item)`` of every number of a (nested) sequence: ``detection_sigma[1][2]``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()  # a 0-d array: its number
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        yield label, value
        return
    for i, item in enumerate(value):
        yield from _items(item, f"{label}[{i}]")


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def check_ranges(settings, section: str, source: str | None = None) -> None:
    """Refuse a value of the frozen dataclass ``settings`` outside its field's :class:`Range` with a
    ``ValueError`` naming ``section.field``, the value and the range; the orders are checked once
    every field lies in its range. ``source``: where the settings come from, for the error."""
    where = source or f"conf/runtime/{section}.yaml, or the override of that name"
    fields = [f for f in dataclasses.fields(settings) if RANGE in f.metadata]

    def refuse(rng: Range, what: str) -> None:
        raise ValueError(f"{section}.{what} ({'; '.join(s for s in (rng.note, where) if s)})")

    for f in fields:
        rng, value = f.metadata[RANGE], getattr(settings, f.name)
        if value is None:
            continue  # null, where the kind allows it (check_kinds)
        kind = _kind(f.type)[0]
        if rng.keys is not None:
            if not isinstance(value, Mapping):
                refuse(rng, f"{f.name}={value!r} must be a mapping of {', '.join(rng.keys)}")
            unknown = ", ".join(repr(k) for k in value if k not in rng.keys)
            if unknown:
                refuse(rng, f"{f.name} has no key {unknown}: it takes {', '.join(rng.keys)}")
            items = [(f"{f.name}.{k}", x, rng.keys[k]) for k, x in value.items()]
        elif kind in ("float", "int"):
            items = [(f.name, value, rng.interval)]
        else:  # a sequence: each number, nested or not
            items = [(label, x, rng.interval) for label, x in _items(value, f.name)]
            if isinstance(value, (str, bytes)) or not all(_is_number(x) for _, x, _ in items):
                refuse(rng, f"{f.name}={value!r} must be a list of numbers")
            if rng.size is not None and len(value) != rng.size:
                refuse(rng, f"{f.name}={value!r} must hold {rng.size} numbers")
        for label, x, interval in items:
            if not _is_number(x):
                refuse(rng, f"{label}={x!r} must be a number")
            failed = _failed(interval, label, x)
            if failed:
                refuse(rng, f"{label}={x!r} must lie in {_allowed(interval, kind == 'int')}: {failed} fails")
        if rng.increasing and any(b <= a for (_, a, _), (_, b, _) in zip(items, items[1:])):
            refuse(rng, f"{f.name}={value!r} must increase")
    for f in fields:
        rng = f.metadata[RANGE]
        if rng.order is None:
            continue
        op, _, other = rng.order.partition(" ")
        value, bound = getattr(settings, f.name), getattr(settings, other)
        if value is not None and bound is not None and not _ORDER[op](value, bound):
            refuse(rng, f"{f.name}={value!r} must be {op} {section}.{other}={bound!r}")


def check_settings(settings, section: str, source: str | None = None) -> None:
    """:func:`check_kinds`, then :func:`check_ranges`: what every settings dataclass calls first."""
    check_kinds(settings, section)
    check_ranges(settings, section, source)
