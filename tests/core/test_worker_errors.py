"""A conversion run in a worker process reports bad input as the class it was raised as."""

from __future__ import annotations

import pytest
from space_time_sketch.addon import errors
from space_time_sketch.addon.errors import ConvertError, input_error
from space_time_sketch.stc_core.errors import (
    DloaError,
    ManifestError,
    MatchError,
    StcError,
    StrokeFileError,
)


@pytest.mark.parametrize(
    "cls", [MatchError, DloaError, errors.KeyWriteError, errors.BakeError, ConvertError]
)
def test_plain_input_errors_come_back_as_their_class(cls: type[StcError]) -> None:
    message = "body line thigh_fk.L:shin_fk.L: bone 'MCH-shin_ik.L' has an IK chain"
    exc = input_error(cls.__name__, message)
    assert type(exc) is cls and str(exc) == message


def test_errors_built_from_fields_and_unknown_names_come_back_as_convert_errors() -> None:
    for name in (StrokeFileError.__name__, ManifestError.__name__, "NoSuchError", ""):
        exc = input_error(name, "stroke.json: strokes[0].points: missing")
        assert type(exc) is ConvertError
        assert str(exc) == "stroke.json: strokes[0].points: missing"
