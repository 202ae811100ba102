"""Packaging rules: stc_core is pure, the manifest says what the issue asks."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "stc_core"
ALLOWED_TOP = {"numpy", "scipy", "__future__"} | set(sys.stdlib_module_names)
FORBIDDEN = {"bpy", "mathutils", "bmesh", "bpy_extras", "gpu", "addon_utils"}


def _core_files() -> list[Path]:
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 3
    return files


@pytest.mark.parametrize("path", _core_files(), ids=lambda p: p.name)
def test_core_imports_only_numpy_scipy_stdlib_or_itself(path: Path) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.name.split(".")[0]
                assert top in ALLOWED_TOP, f"{path.name}:{node.lineno} imports {alias.name}"
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                top = (node.module or "").split(".")[0]
                assert top in ALLOWED_TOP, f"{path.name}:{node.lineno} imports {node.module}"
            else:
                # Relative imports must stay inside stc_core.
                depth = len(path.relative_to(CORE).parts) - 1
                assert node.level <= depth + 1, f"{path.name}:{node.lineno} leaves stc_core"


def test_core_imports_without_blender() -> None:
    """Import every stc_core module in a Python where bpy & co cannot be imported."""
    code = (
        "import sys, pkgutil, importlib\n"
        f"for m in {sorted(FORBIDDEN)!r}: sys.modules[m] = None\n"
        "import space_time_sketch.stc_core as core\n"
        "for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):\n"
        "    importlib.import_module(info.name)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {sorted(FORBIDDEN)!r}"
        " and sys.modules[m] is not None]\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_manifest() -> None:
    m = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert m["id"] == "space_time_sketch"
    assert m["name"] == "Space-Time Sketch"
    assert m["blender_version_min"] == "4.5.0"
    assert set(m["permissions"]) == {"files"}
    assert m["permissions"]["files"].strip()
    assert all(lic.startswith("SPDX:") for lic in m["license"])
    wheels = m["wheels"]
    for py in ("cp311", "cp313"):
        for plat in ("manylinux", "macosx_14_0_arm64", "x86_64.whl", "win_amd64"):
            assert any(py in w and plat in w for w in wheels), (py, plat)
    excluded = m["build"]["paths_exclude_pattern"]
    for d in ("/tests/", "/bench/", "/tools/", "/.venv/"):
        assert d in excluded
    assert not list((ROOT / "wheels").glob("*.whl")) or _wheels_untracked()


def _wheels_untracked() -> bool:
    proc = subprocess.run(
        ["git", "ls-files", "wheels"], cwd=ROOT, capture_output=True, text=True, check=False
    )
    return proc.stdout.strip() == ""


def test_one_top_level_package() -> None:
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    pkgs = py["tool"]["setuptools"]["packages"]
    assert {p.split(".")[0] for p in pkgs} == {"space_time_sketch"}
    assert py["project"]["scripts"]["stc"] == "space_time_sketch.addon.batch.cli:main"


def test_wheel_has_one_top_level_package(tmp_path: Path) -> None:
    """``pip install .`` puts exactly one top-level name into site-packages."""
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    import zipfile

    (wheel,) = tmp_path.glob("*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"space_time_sketch"}, tops
    assert "space_time_sketch/stc_core/strokes/stroke.py" in names
    # Every sub-package of the source tree is in the wheel (the list in pyproject is explicit).
    for init in ROOT.glob("*/**/__init__.py"):
        rel = init.relative_to(ROOT).as_posix()
        if rel.split("/")[0] not in {
            "tests",
            "bench",
            "tools",
            "build",
            "wheels",
        } and not rel.startswith("."):
            assert f"space_time_sketch/{rel}" in names, rel
    assert not any("/tests/" in n or n.startswith("space_time_sketch/tests") for n in names)
    assert any(n.endswith("entry_points.txt") for n in names)


def test_readme_tree_names_every_sub_package() -> None:
    """The README's "How it is built" tree has one line per sub-package of the source."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## How it is built", 1)[1].split("\n## ", 1)[0]
    tree = section.split("```", 2)[1]
    listed: list[str] = []
    parent = ""
    for line in tree.splitlines():
        name = (
            line.split(" ", 1)[0]
            if line and not line.startswith(" ")
            else line.strip().split(" ")[0]
        )
        if not name.endswith("/"):
            continue
        if line.startswith(" "):
            listed.append(parent + name)
        else:
            parent = name
            listed.append(name)
    packages = sorted(
        init.parent.relative_to(ROOT).as_posix() + "/"
        for d in ("stc_core", "addon", "operators", "panels")
        for init in (ROOT / d).rglob("__init__.py")
    )
    assert sorted(listed) == packages


def test_core_public_api_names_resolve_to_their_stage_modules() -> None:
    """Every name in ``stc_core.__all__`` resolves, eagerly or on first use, to a stage module."""
    import space_time_sketch.stc_core as core

    for name in core.__all__:
        obj = getattr(core, name)
        module = getattr(obj, "__module__", None)
        if module is not None:
            assert module.startswith("space_time_sketch.stc_core."), (name, module)
    with pytest.raises(AttributeError, match="no attribute"):
        _ = core.not_a_name  # type: ignore[attr-defined]
