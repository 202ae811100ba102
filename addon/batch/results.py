"""What one shot of a batch gave: the summary ``--json`` prints and the report stores.

No ``bpy`` here: the parent of ``stc convert --jobs N`` only schedules.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPORT_FORMAT = "stc-report"
#: The fields of each shot in ``--report``, in order.
REPORT_FIELDS = (
    "input",
    "output",
    "status",
    "kind",
    "frames",
    "bones",
    "keys",
    "seconds",
    "error",
)


@dataclass
class ConvertResult:
    """Summary of one input of a batch (``stc convert --json`` prints these).

    ``status`` is ``ok``, ``skipped`` (``--skip-existing``: the output was up to
    date) or ``failed``; a failure's ``error_class`` is ``bad input`` (exit 2)
    or ``internal`` (exit 1), and ``rig_error`` marks a rig-level failure shared
    by every shot on that rig.
    """

    input: str
    output: str | None
    ok: bool
    error: str | None = None
    status: str = "ok"
    error_class: str | None = None
    rig_error: bool = False
    row: int | None = None
    kind: str | None = None
    frames: list[int] = field(default_factory=list)
    bones: list[str] = field(default_factory=list)
    keys: int = 0
    previews: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def failed(
        cls,
        src: str | Path,
        error: str,
        error_class: str,
        *,
        rig_error: bool = False,
        row: int | None = None,
    ) -> ConvertResult:
        """A shot that wrote nothing: *error* and its class (``bad input``, ``internal``)."""
        return cls(
            input=str(src),
            output=None,
            ok=False,
            error=error,
            status="failed",
            error_class=error_class,
            rig_error=rig_error,
            row=row,
        )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ConvertResult:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})

    def to_report(self) -> dict[str, Any]:
        """The shot's entry in ``--report``: :data:`REPORT_FIELDS` (bones as a count)."""
        d = self.to_dict()
        d["bones"] = len(self.bones)
        d["frames"] = list(self.frames) or None
        return {k: d[k] for k in REPORT_FIELDS} | {"row": self.row, "error_class": self.error_class}


def write_report(path: Path, results: Sequence[ConvertResult]) -> None:
    """Write the batch report at *path* atomically (a temp file beside it, then renamed)."""
    counts = {s: sum(r.status == s for r in results) for s in ("ok", "skipped", "failed")}
    doc = {
        "format": REPORT_FORMAT,
        "version": 1,
        "counts": counts,
        "shots": [r.to_report() for r in results],
    }
    tmp = path.with_name(f".{path.name}.stc-tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
