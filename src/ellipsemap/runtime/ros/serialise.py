"""The map as plain data: ``MapElement``s as dicts and one line of JSON per map (the replay's
JSONL, the node's ``std_msgs/String``), numpy values as Python numbers, non-finite ones as null."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np


def _plain(x):
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to null."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def element_dict(e) -> dict:
    """``MapElement.as_dict()`` (the same keys and values, without its deep copy: it runs per scan)."""
    if isinstance(e, dict):
        return dict(e)
    if dataclasses.is_dataclass(e) and hasattr(e, "as_dict"):
        d = {f.name: getattr(e, f.name) for f in dataclasses.fields(e)}
        d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
        if hasattr(e, "status"):
            d["status"] = e.status
        return d
    return e.as_dict()


def map_to_json(elements, stamp: float | None = None) -> str:
    """One line of JSON: ``{"stamp", "n", "n_confirmed", "elements": [MapElement.as_dict()...]}``;
    numpy scalars as numbers, non-finite numbers as null."""
    items = [element_dict(e) for e in elements]
    record = {
        "stamp": stamp,
        "n": len(items),
        "n_confirmed": sum(1 for e in items if e.get("confirmed")),
        "elements": items,
    }
    try:
        return json.dumps(record, separators=(",", ":"), allow_nan=False)
    except (ValueError, TypeError):  # a NaN / inf, or a numpy bool or int: the slow, careful way
        return json.dumps(_plain(record), separators=(",", ":"), allow_nan=False)
