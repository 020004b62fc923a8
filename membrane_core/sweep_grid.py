"""The sweep grid: ``--set KEY=START:STOP:STEP`` and ``KEY=v1,v2`` items, and the grid's
points in order, each tagged with its warm-start chain (docs/sweep.md)."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

from .io.case_schema import CaseError
from .io.case import parse_value
from .sweep_store import _cell

MAX_POINTS = 1_000_000

def _number(text: str, item: str) -> int | float:
    t = text.strip()
    try:
        v = int(t)
    except ValueError:
        try:
            v = float(t)
        except ValueError:
            raise CaseError(f"--set {item!r}: {t!r} is not a number") from None
    if not math.isfinite(v):
        raise CaseError(f"--set {item!r}: {t!r} is not a finite number")
    return v


def _range(item: str, text: str) -> list[int | float]:
    parts = text.split(":")
    if len(parts) != 3 or not all(p.strip() for p in parts):
        raise CaseError(f"--set {item!r}: a range is START:STOP:STEP, e.g. flow.alpha_deg=0:10:2")
    start, stop, step = (_number(p, item) for p in parts)
    if step == 0:
        raise CaseError(f"--set {item!r}: STEP must not be zero")
    span = (stop - start) / step
    if span < -1e-9:
        raise CaseError(f"--set {item!r}: STEP {step} does not go from {start} towards {stop}")
    if not span < MAX_POINTS:             # also a step so small that the count overflows
        raise CaseError(f"--set {item!r}: {span:.3g} values is too many (at most {MAX_POINTS})")
    n = int(math.floor(span + 1e-9)) + 1   # inclusive stop, with float tolerance
    if n > MAX_POINTS:
        raise CaseError(f"--set {item!r}: {n} values is too many (at most {MAX_POINTS})")
    if all(isinstance(v, int) for v in (start, stop, step)):
        return [start + i * step for i in range(n)]
    # start + i * step (no accumulation), cleaned of representation noise: 0.1 * 3 -> 0.3
    return [float(f"{start + i * step:.12g}") for i in range(n)]


def parse_grid(items: Iterable[str]) -> dict[str, list]:
    """Parse ``KEY=START:STOP:STEP`` (inclusive stop, float tolerance 1e-9 of a step) and
    ``KEY=v1,v2,v3`` items into an ordered ``{dotted key: [values]}``. Integer bounds give
    integers; list values are read like case-file values (numbers, booleans, strings).
    Raises CaseError with a one-line message on bad input."""
    grid: dict[str, list] = {}
    for item in items:
        if "=" not in item:
            raise CaseError(f"--set {item!r}: expected KEY=START:STOP:STEP or KEY=v1,v2,...")
        key, value = (s.strip() for s in item.split("=", 1))
        if not key or not all(key.split(".")):
            raise CaseError(f"--set {item!r}: bad key {key!r}")
        if key in grid:
            raise CaseError(f"--set {item!r}: {key} is swept twice")
        if not value:
            raise CaseError(f"--set {item!r}: no values")
        if ":" in value:
            values = _range(item, value)
        else:
            parts = [p.strip() for p in value.split(",")]
            if parts and parts[-1] == "" and len(parts) > 1:
                parts = parts[:-1]      # "KEY=5," is a one-value sweep
            if not all(parts):
                raise CaseError(f"--set {item!r}: empty value in the list")
            values = []
            for p in parts:
                v = parse_value(p)
                if isinstance(v, (list, dict)):
                    raise CaseError(f"--set {item!r}: a swept value must be a scalar, got {p!r}")
                if isinstance(v, float) and not math.isfinite(v):
                    raise CaseError(f"--set {item!r}: {p!r} is not a finite number")
                values.append(v)
            if len(set(map(_cell, values))) != len(values):
                raise CaseError(f"--set {item!r}: repeated value")
        grid[key] = values
    return grid


def is_sweep_item(item: str) -> bool:
    """True when a --set item sweeps (``K=a:b:c`` or ``K=a,b``); False for a fixed
    ``K=VALUE`` override (lists like ``mesh.divisions=[6,10]`` and quoted strings are fixed)."""
    if "=" not in item:
        return False
    value = item.split("=", 1)[1].strip()
    if value.startswith(("[", "{", '"', "'")):
        return False
    return ":" in value or "," in value


@dataclass(frozen=True)
class Point:
    index: int                    # position in grid order
    values: tuple                 # one value per swept key
    line: int                     # the warm-start chain it belongs to
    start: bool                   # first point of its chain (cold start)


def grid_points(grid: Mapping[str, Sequence], segment: int | None = None) -> list[Point]:
    """The grid in order (last axis fastest), each point tagged with its warm-start chain."""
    if not grid:
        raise CaseError("sweep: give at least one --set KEY=START:STOP:STEP (or KEY=v1,v2,...)")
    axes = [list(v) for v in grid.values()]
    if any(not a for a in axes):
        raise CaseError("sweep: an axis has no values")
    total = math.prod(len(a) for a in axes)
    if total > MAX_POINTS:
        raise CaseError(f"sweep: {total} points is too many (at most {MAX_POINTS})")
    n_last = len(axes[-1])
    seg = n_last if not segment else max(1, int(segment))
    out = []
    for i, values in enumerate(itertools.product(*axes)):
        k = i % n_last
        out.append(Point(i, tuple(values), line=(i // n_last) * (-(-n_last // seg)) + k // seg, start=k % seg == 0))
    return out
