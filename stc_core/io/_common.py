"""Shared by every reader: size limits, JSON tree validation, safe XML."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Final

from ..errors import StrokeFileError

#: Largest file any reader accepts, in bytes (64 MiB).
MAX_FILE_BYTES: Final = 64 * 1024 * 1024
#: Largest number of raw samples in one stroke.
MAX_POINTS_PER_STROKE: Final = 2_000_000

ERR_UNKNOWN_KEYS = "unknown key(s)"
ERR_MISSING = "is required"
ERR_NOT_NUMBER = "must be a finite number"
ERR_TOO_BIG = "file is larger than the limit"
ERR_TOO_MANY = "more samples than the limit"
ERR_JSON = "invalid JSON"


def package_data_path(*parts: str) -> Path:
    """Path of a file shipped in ``stc_core/data``.

    Examples
    --------
    >>> package_data_path("strokes", "keys.json").name
    'keys.json'
    >>> package_data_path("stc-stroke-1.schema.json").is_file()
    True
    """
    return Path(__file__).resolve().parent.parent.joinpath("data", *parts)


def _kind(value: object) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else type(value).__name__
    )


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def parse_json_tree(data: str | bytes, source: str = "<string>") -> object:
    """JSON text -> tree by the readers' rules: size limit, UTF-8, no NaN, unique keys.

    Every failure is a :class:`~.errors.StrokeFileError` naming *source* (and the
    line and column for malformed JSON). Shared by the stroke and shot readers.
    """
    if len(data) > MAX_FILE_BYTES:
        raise StrokeFileError(source, "", f"{ERR_TOO_BIG} ({len(data)} > {MAX_FILE_BYTES} bytes)")
    if isinstance(data, bytes | bytearray):
        try:
            text = bytes(data).decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise StrokeFileError(source, "", f"not UTF-8 text (byte {exc.start})") from None
    else:
        text = data
    try:
        tree = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise StrokeFileError(
            source, f"line {exc.lineno} column {exc.colno}", f"{ERR_JSON}: {exc.msg}"
        ) from None
    except RecursionError:
        raise StrokeFileError(source, "", f"{ERR_JSON}: nested too deeply") from None
    except ValueError as exc:  # NaN/Infinity, duplicate keys, oversized integers
        raise StrokeFileError(source, "", f"{ERR_JSON}: {exc}") from None
    return tree


def _read_bytes(path: Path, source: str) -> bytes:
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except (OSError, ValueError) as exc:  # ValueError: NUL in the path
        raise StrokeFileError(
            source, "", f"cannot read ({getattr(exc, 'strerror', None) or exc})"
        ) from None
    if len(data) > MAX_FILE_BYTES:
        raise StrokeFileError(source, "", f"{ERR_TOO_BIG} ({MAX_FILE_BYTES} bytes)")
    return data


ERR_DTD = "DOCTYPE/ENTITY declarations are not allowed"
ERR_XML = "invalid XML"

_XML_NS = "{http://www.w3.org/XML/1998/namespace}"
_DTD_RE: Final = re.compile(rb"<!\s*(doctype|entity)", re.IGNORECASE)


def _local(tag: object) -> str:
    """Tag name without namespace (comments/PIs give a non-str tag)."""
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def parse_xml_safely(data: bytes, source: str) -> ET.Element:
    """Parse XML bytes, refusing DTDs and entity declarations before parsing.

    Examples
    --------
    >>> parse_xml_safely(b"<ink/>", "x").tag
    'ink'
    >>> try:
    ...     parse_xml_safely(b'<!DOCTYPE x [<!ENTITY a "b">]><ink/>', "x")
    ... except StrokeFileError as exc:
    ...     print(exc)
    x: DOCTYPE/ENTITY declarations are not allowed
    """
    if len(data) > MAX_FILE_BYTES:
        raise StrokeFileError(source, "", f"{ERR_TOO_BIG} ({MAX_FILE_BYTES} bytes)")
    # The raw-byte check covers ASCII-compatible encodings; UTF-16/32 documents
    # are decoded first so that the declaration cannot hide between NUL bytes.
    text = data
    for bom, codec in (
        (b"\xff\xfe\x00\x00", "utf-32-le"),
        (b"\x00\x00\xfe\xff", "utf-32-be"),
        (b"\xff\xfe", "utf-16-le"),
        (b"\xfe\xff", "utf-16-be"),
    ):
        if data.startswith(bom):
            try:
                text = data[len(bom) :].decode(codec).encode("utf-8")
            except UnicodeDecodeError:
                raise StrokeFileError(source, "", f"{ERR_XML}: bad {codec} text") from None
            break
    else:
        if b"\x00" in data:
            raise StrokeFileError(source, "", f"{ERR_XML}: NUL byte (UTF-16 needs a BOM)")
    if _DTD_RE.search(data) or _DTD_RE.search(text):
        raise StrokeFileError(source, "", ERR_DTD)
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise StrokeFileError(source, f"line {line} column {col}", ERR_XML) from None
    except LookupError as exc:  # <?xml encoding="..."?> names a codec Python lacks
        raise StrokeFileError(source, "", f"{ERR_XML}: {exc}") from None
    except (ValueError, RecursionError) as exc:
        raise StrokeFileError(source, "", f"{ERR_XML}: {exc}") from None
