"""Build the Blender extension zips with Blender's own ``blender_ext.py``.

1. Download every wheel the manifest lists into ``./wheels`` (skipped when present).
2. ``blender_ext.py build --split-platforms`` into ``dist/`` (one zip a platform).
3. ``blender_ext.py validate`` each zip against Blender's tag list.

Run with a Python that has the ``bpy`` wheel installed (``.venv/bin/python``)::

    .venv/bin/python tools/build_extension.py [--output-dir dist]

Prints the paths of the built zips, one a line, last.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PLATFORM_TAGS = {"manylinux", "macosx", "win"}


def blender_tool_paths() -> tuple[Path, Path]:
    """(blender_ext.py, tags.py) shipped inside the installed bpy wheel."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("build_extension: bpy is not installed in this Python")
    base = Path(next(iter(spec.submodule_search_locations)))
    for ver in sorted(base.iterdir(), reverse=True):
        tool = ver / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
        tags = ver / "scripts" / "modules" / "_bpy_internal" / "extensions" / "tags.py"
        if tool.is_file():
            return tool, tags
    sys.exit(f"build_extension: blender_ext.py not found under {base}")


def download_wheels(manifest: dict[str, object]) -> None:
    wheels = manifest.get("wheels", [])
    assert isinstance(wheels, list)
    for rel in wheels:
        path = ROOT / rel
        if path.is_file():
            continue
        name, version, py_tag, abi_tag, plat = path.name[: -len(".whl")].split("-")
        pyver = f"{py_tag[2]}.{py_tag[3:]}"
        plat_tag = plat.split(".")[-1]
        cmd = [
            sys.executable,
            "-m",
            "pip",
            "download",
            "-q",
            "--disable-pip-version-check",
            "--no-deps",
            "--only-binary=:all:",
            "--implementation",
            "cp",
            "--python-version",
            pyver,
            "--abi",
            abi_tag,
            "--platform",
            plat_tag,
            "-d",
            str(path.parent),
            f"{name}=={version}",
        ]
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(cmd, check=True)
        if not path.is_file():
            sys.exit(f"build_extension: pip did not produce {path.name}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    args = ap.parse_args(argv)
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    download_wheels(manifest)
    tool, tags = blender_tool_paths()
    out: Path = args.output_dir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{manifest['id']}-{manifest['version']}"
    for old in out.glob(f"{stem}*.zip"):
        old.unlink()
    subprocess.run(
        [
            sys.executable,
            str(tool),
            "build",
            "--source-dir",
            str(ROOT),
            "--output-dir",
            str(out),
            "--split-platforms",
            "--valid-tags",
            str(tags),
        ],
        check=True,
    )
    zips = sorted(out.glob(f"{stem}*.zip"))
    if not zips:
        sys.exit("build_extension: no zip was built")
    for z in zips:
        subprocess.run(
            [sys.executable, str(tool), "validate", "--valid-tags", str(tags), str(z)], check=True
        )
    for z in zips:
        print(z)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
