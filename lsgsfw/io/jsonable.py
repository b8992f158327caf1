"""Plain JSON values from the nested dicts and lists that results and metadata are made of."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def jsonable(value: Any) -> Any:
    """``value`` with dicts and lists (tuples become lists) converted recursively, numpy scalars as
    Python scalars and non-finite floats as None (strict JSON has no NaN); anything else unchanged."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
