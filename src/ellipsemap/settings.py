"""The kinds of the settings dataclasses' scalar fields, checked where the settings are made.

A setting of the wrong kind (``sigma_a="0.3"`` from a caller, ``min_hits: 4.5`` in a YAML) must
stop the runtime at load with the setting's name, not fail on every scan once it runs. A field
annotated ``float``, ``int``, ``bool`` or ``str`` (``| None`` allowing None) is checked; a float
field takes an int and stores it as a float, an int field takes an integral number only.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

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
