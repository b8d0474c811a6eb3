"""The base of every recipe section: frozen, unknown fields refused, every float finite (no nan / inf), and
no boolean where a number is meant (pydantic's lax mode reads `seed: true` as 1)."""

from __future__ import annotations

import functools
import types
import typing

from pydantic import BaseModel, ConfigDict, model_validator
from pydantic_core import PydanticCustomError


def _strip(tp):
    """The type under Annotated[...] and Optional[...] (None dropped from a union of one other type)."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _strip(args[0])
    return tp


def _number_name(tp) -> str | None:
    tp = _strip(tp)
    return {int: "an integer", float: "a number"}.get(tp)


@functools.cache
def _numbers_in(cls: type, field: str) -> tuple[str | None, tuple[str | None, ...] | str | None]:
    """(what the field is when it is a number, what its items are when it is a list or tuple of numbers)."""
    tp = _strip(cls.model_fields[field].annotation)
    scalar = _number_name(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is list and args:
        return scalar, _number_name(args[0])
    if origin is tuple and args:
        if len(args) == 2 and args[1] is Ellipsis:
            return scalar, _number_name(args[0])
        return scalar, tuple(_number_name(a) for a in args)
    return scalar, None


BOOL_NUMBER = "bool_number"  # the error's type; its ctx["field"] is the field (recipe._format_validation)


def _bool_refused(field: str, value: bool, meant: str, where: str = ""):
    return PydanticCustomError(
        BOOL_NUMBER, "{where}{value} is a boolean, not {meant}",
        {"field": field, "where": where, "value": str(value).lower(), "meant": meant},
    )


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    # a model validator, not a field one: pydantic allows no before-validator on a discriminator field
    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data):
        if not isinstance(data, dict):
            return data
        for field, value in data.items():
            if not isinstance(value, bool | list | tuple) or field not in cls.model_fields:
                continue
            scalar, items = _numbers_in(cls, field)
            if isinstance(value, bool):
                if scalar:
                    raise _bool_refused(field, value, scalar)
            elif items:
                for i, item in enumerate(value):
                    meant = items if isinstance(items, str) else items[i] if i < len(items) else None
                    if isinstance(item, bool) and meant:
                        raise _bool_refused(field, item, meant, f"item {i}: ")
        return data
