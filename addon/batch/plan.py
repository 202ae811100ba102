"""The shots of a command-line batch: inputs and options -> complete shots, no ``bpy``.

A manifest gives its shots itself (:func:`~...stc_core.io.manifest.read_manifest`);
inputs given on the command line become shots here, with the same defaults, so
both run through one :func:`.runner.run_batch`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ...stc_core.io.manifest import ShotDefaults, ShotSpec
from ..errors import ConvertError


def batch_outputs(
    inputs: Sequence[str | Path], *, output: Path | None, output_dir: Path | None
) -> list[Path]:
    """The output of each input: *output* for one input, else ``output_dir/<stem>.blend``."""
    if (output is None) == (output_dir is None):
        raise ConvertError("give exactly one of --output or --output-dir")
    if output is not None:
        if len(inputs) != 1:
            raise ConvertError("--output takes one input; use --output-dir for several")
        return [output]
    assert output_dir is not None
    if not output_dir.is_dir():
        raise ConvertError(f"{output_dir}: output folder does not exist")
    stems = [Path(p).stem for p in inputs]
    if len(set(stems)) != len(stems):
        dup = next(s for s in stems if stems.count(s) > 1)
        raise ConvertError(f"two inputs would both write {dup}.blend in {output_dir}")
    return [output_dir / f"{s}.blend" for s in stems]


def shots_from_inputs(
    inputs: Sequence[str | Path], defaults: ShotDefaults, *, output: Path | None
) -> list[ShotSpec]:
    """One shot per input, every column from *defaults* (``--rig`` and ``--line`` required)."""
    if defaults.rig is None:
        raise ConvertError("--rig is required (or give a --manifest whose rows name the rig)")
    if defaults.line is None:
        raise ConvertError("--line is required (or give a --manifest whose rows name it)")
    outs = batch_outputs(inputs, output=output, output_dir=defaults.output_dir)
    return [
        ShotSpec(
            index=i,
            row=i + 1,
            input=Path(src),
            rig=defaults.rig,
            line=defaults.line,
            output=out,
            armature=defaults.armature,
            camera=defaults.camera,
            frames=defaults.frames,
            fps=defaults.fps,
            mode=defaults.mode,
            parameterisation=defaults.parameterisation,
            dynamics=defaults.dynamics,
        )
        for i, (src, out) in enumerate(zip(inputs, outs, strict=True))
    ]


def previews_for(output: Path, previews: Sequence[Path], *, single: bool) -> tuple[Path, ...]:
    """The previews of one output: as given for a single shot (``--output``), else beside
    each output of the batch and named after it."""
    if single:
        return tuple(previews)
    return tuple(output.with_suffix(p.suffix) for p in previews)
