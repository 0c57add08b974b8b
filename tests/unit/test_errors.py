"""shared.errors: the one pydantic ValidationError -> InvalidInput conversion."""

from __future__ import annotations

import pytest
from pydantic import BaseModel, Field, ValidationError

from shared.errors import InvalidInput, describe_errors, invalid_input


class _Model(BaseModel):
    a: int = Field(ge=0)
    b: str


def _error() -> ValidationError:
    with pytest.raises(ValidationError) as info:
        _Model(a=-1)
    return info.value


def test_invalid_input_names_each_location_with_prefix():
    exc = invalid_input(_error(), "bad thing: ")
    assert isinstance(exc, InvalidInput)
    assert exc.message == ("bad thing: a: Input should be greater than or equal to 0; b: Field required")


def test_limit_where_and_skip():
    errors = _error().errors()
    assert describe_errors(errors, limit=1) == "a: Input should be greater than or equal to 0"
    assert describe_errors([{"loc": ("body",), "msg": "m"}], where="request", skip=("body",)) == "request: m"
    assert describe_errors([{"loc": ()}]) == "input: invalid"
