"""Hypothesis strategies for every wire message: valid by construction, of every schema.

pydantic v2 has no hypothesis plugin, so ``models(cls)`` derives a strategy from each field's
annotation and its own constraints (``ge``/``gt``/``le``/``lt``, ``min_length``/``max_length``,
``Literal``, enums, optional and nested records, lists, dicts). A record whose model validator ties
fields together (byte sizes, shapes, ordered bounds) gets a strategy written by hand below
(``_BY_HAND``), as does a field whose validator constrains its items (``_FIELDS``); every draw is
validated, so a new cross-field validator without a strategy here fails loudly (``InvalidDraw``)
instead of being skipped.
"""

from __future__ import annotations

import enum
import functools
import math
import struct
import types
import typing
from collections.abc import Callable
from typing import Any, Literal

import annotated_types as at
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from schemas.base import DTYPE_ITEMSIZE, ArrayData, Image
from schemas.belief import OccupancyGrid
from schemas.limits import MAX_RANGE_M
from schemas.perception import Observation
from schemas.simulator import LaserScan

MAX_LIST = 5
"""Extra items drawn above a list's minimum length (keeps messages small)."""
MAX_TEXT = 40
MAX_SIDE = 6
"""Largest image and grid side drawn, pixels or cells."""


class InvalidDraw(AssertionError):
    """A strategy drew a message its schema rejects: the strategy is wrong, not the codec."""


def _bounds(info: FieldInfo) -> tuple[Any, Any, bool, bool]:
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if isinstance(m, at.Ge):
            lo = m.ge
        elif isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Le):
            hi = m.le
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
    return lo, hi, lo_open, hi_open


def _lengths(info: FieldInfo) -> tuple[int, int | None]:
    lo = next((m.min_length for m in info.metadata if isinstance(m, at.MinLen)), 0)
    hi = next((m.max_length for m in info.metadata if isinstance(m, at.MaxLen)), None)
    return lo, hi


def _floats(info: FieldInfo) -> st.SearchStrategy[float]:
    lo, hi, lo_open, hi_open = _bounds(info)
    return st.floats(min_value=lo, max_value=hi, exclude_min=lo_open and lo is not None,
                     exclude_max=hi_open and hi is not None, allow_nan=False, allow_infinity=False)


def _integers(info: FieldInfo) -> st.SearchStrategy[int]:
    lo, hi, lo_open, hi_open = _bounds(info)
    low = -(2**63) if lo is None else int(lo) + int(lo_open)
    high = 2**63 - 1 if hi is None else int(hi) - int(hi_open)
    return st.integers(min_value=low, max_value=high)


def _sized(info: FieldInfo) -> tuple[int, int]:
    lo, hi = _lengths(info)
    top = lo + MAX_LIST if hi is None else min(hi, lo + MAX_LIST)
    return lo, top


def for_type(annotation: Any, info: FieldInfo) -> st.SearchStrategy[Any]:
    """A strategy of values of ``annotation`` within the constraints of field ``info``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:  # a constrained alias (schemas.limits.Nats) inside a list or a union
        inner = FieldInfo.merge_field_infos(info, *(a for a in args[1:] if isinstance(a, FieldInfo)))
        inner.metadata = [*inner.metadata, *(a for a in args[1:] if not isinstance(a, FieldInfo))]
        return for_type(args[0], inner)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*[st.none() if a is type(None) else for_type(a, info) for a in args])
    if origin is Literal:
        return st.sampled_from(args)
    if origin is list:
        lo, hi = _sized(info)
        return st.lists(for_type(args[0], FieldInfo()), min_size=lo, max_size=hi)
    if origin is dict:
        lo, hi = _sized(info)
        return st.dictionaries(for_type(args[0], FieldInfo()), for_type(args[1], FieldInfo()), min_size=lo,
                               max_size=hi)
    if isinstance(annotation, type):
        if issubclass(annotation, BaseModel):
            return models(annotation)
        if issubclass(annotation, enum.Enum):
            return st.sampled_from(list(annotation))
        if annotation is bool:
            return st.booleans()
        if annotation is int:
            return _integers(info)
        if annotation is float:
            return _floats(info)
        if annotation is str:
            pattern = next((m.pattern for m in info.metadata if getattr(m, "pattern", None)), None)
            if pattern is not None:
                return st.from_regex(pattern, fullmatch=True)
            lo, hi = _lengths(info)
            return st.text(min_size=lo, max_size=MAX_TEXT if hi is None else min(hi, MAX_TEXT))
        if annotation is bytes:
            lo, hi = _lengths(info)
            return st.binary(min_size=lo, max_size=lo + 64 if hi is None else min(hi, lo + 64))
    raise TypeError(f"no strategy for the annotation {annotation!r}: add one to tests/strategies.py")


def _validated(cls: type[BaseModel]) -> Callable[[dict[str, Any]], BaseModel]:
    def build(values: dict[str, Any]) -> BaseModel:
        try:
            return cls.model_validate(values)
        except ValidationError as exc:
            raise InvalidDraw(f"the strategy of {cls.__name__} drew an invalid record (a cross-field validator? "
                              f"write its strategy in tests/strategies.py): {exc}") from exc
    return build


def fields_of(cls: type[BaseModel], **overrides: st.SearchStrategy[Any]) -> st.SearchStrategy[BaseModel]:
    """Records of ``cls`` from each field's derived strategy (``overrides`` by field name first)."""
    parts: dict[str, st.SearchStrategy[Any]] = {}
    for name, info in cls.model_fields.items():
        field = _FIELDS.get((cls, name))
        parts[name] = overrides.get(name) or (field() if field else for_type(info.annotation, info))
    return st.fixed_dictionaries(parts).map(_validated(cls))


@functools.cache
def models(cls: type[BaseModel]) -> st.SearchStrategy[BaseModel]:
    """Valid records of ``cls`` (messages and the records inside them)."""
    by_hand = _BY_HAND.get(cls)
    return by_hand() if by_hand is not None else fields_of(cls)


def message_strategy(cls: type[BaseModel]) -> st.SearchStrategy[BaseModel]:
    """A strategy of valid ``cls`` messages; every draw passes the schema's validators."""
    return models(cls)


def single_valued(info: FieldInfo) -> bool:
    """Whether a field admits one value only (``Literal["teleport"]``): it cannot vary between draws."""
    return typing.get_origin(info.annotation) is Literal and len(typing.get_args(info.annotation)) == 1


# --- records whose validators tie fields together, by hand -----------------------------------------------


@st.composite
def _images(draw: st.DrawFn) -> Image:
    encoding = draw(st.sampled_from(["bgr8", "mono8"]))
    w, h = draw(st.integers(1, MAX_SIDE)), draw(st.integers(1, MAX_SIDE))
    data = draw(st.binary(min_size=w * h * (3 if encoding == "bgr8" else 1),
                          max_size=w * h * (3 if encoding == "bgr8" else 1)))
    return Image(width_px=w, height_px=h, encoding=encoding, data=data)


@st.composite
def _arrays(draw: st.DrawFn) -> ArrayData:
    dtype = draw(st.sampled_from(sorted(DTYPE_ITEMSIZE)))
    shape = tuple(draw(st.lists(st.integers(0, 4), min_size=0, max_size=3)))
    count = math.prod(shape)
    if dtype.startswith("float"):
        width = 32 if dtype == "float32" else 64
        values = draw(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=width), min_size=count,
                               max_size=count))
        data = struct.pack(f"<{count}{'f' if width == 32 else 'd'}", *values)
    else:
        data = draw(st.binary(min_size=count * DTYPE_ITEMSIZE[dtype], max_size=count * DTYPE_ITEMSIZE[dtype]))
    return ArrayData(dtype=dtype, shape=shape, data=data)  # type: ignore[arg-type]


def _scans() -> st.SearchStrategy[BaseModel]:
    @st.composite
    def ranges(draw: st.DrawFn) -> dict[str, Any]:
        beams = draw(st.integers(1, 64))
        lo = draw(st.floats(0.0, MAX_RANGE_M / 2))
        hi = lo + draw(st.floats(1e-3, MAX_RANGE_M / 2))
        beam = st.one_of(st.just(math.nan), st.floats(0.0, 1.0).map(lambda u: u * hi))  # NaN: an invalid beam
        values = draw(st.lists(beam, min_size=beams, max_size=beams))
        return {"beam_count": beams, "range_min_m": lo, "range_max_m": hi,
                "ranges_m": struct.pack(f"<{beams}f", *values)}

    parts = {name: for_type(info.annotation, info) for name, info in LaserScan.model_fields.items()
             if name not in ("beam_count", "range_min_m", "range_max_m", "ranges_m")}
    return st.tuples(st.fixed_dictionaries(parts), ranges()).map(lambda p: _validated(LaserScan)({**p[0], **p[1]}))


def _grids() -> st.SearchStrategy[BaseModel]:
    @st.composite
    def cells(draw: st.DrawFn) -> dict[str, Any]:
        w, h = draw(st.integers(0, MAX_SIDE)), draw(st.integers(0, MAX_SIDE))
        data = draw(st.lists(st.sampled_from([255, 0, 100]), min_size=w * h, max_size=w * h))  # -1, 0, 100 as int8
        return {"width_cells": w, "height_cells": h, "data": bytes(data)}

    parts = {name: for_type(info.annotation, info) for name, info in OccupancyGrid.model_fields.items()
             if name not in ("width_cells", "height_cells", "data")}
    return st.tuples(st.fixed_dictionaries(parts), cells()).map(lambda p: _validated(OccupancyGrid)({**p[0], **p[1]}))


_BY_HAND: dict[type[BaseModel], Callable[[], st.SearchStrategy[Any]]] = {
    Image: _images,
    ArrayData: _arrays,
    LaserScan: _scans,
    OccupancyGrid: _grids,
}
"""Records whose model validator relates several fields."""

_FIELDS: dict[tuple[type[BaseModel], str], Callable[[], st.SearchStrategy[Any]]] = {
    (Observation, "sector_free_m"): lambda: st.lists(st.floats(0.0, MAX_RANGE_M), min_size=1, max_size=1 + MAX_LIST),
}
"""Fields whose items a model validator constrains (``sector_free_m`` must be non-negative)."""
