"""Build the extension zip with Blender's tool, install, enable, disable, uninstall it."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import addon_utils
import bpy
import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG_ID = "space_time_sketch"
MODULE = f"bl_ext.user_default.{PKG_ID}"
OUR_CLASSES = ("STC_OT_import_strokes", "STC_PT_main")


@pytest.fixture(scope="module")
def built_zips(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_extension.py"), "--output-dir", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    zips = sorted(out.glob("*.zip"))
    assert zips, proc.stdout
    return zips


def _linux_zip(zips: list[Path]) -> Path:
    matches = [z for z in zips if "linux_x64" in z.name]
    assert len(matches) == 1, [z.name for z in zips]
    return matches[0]


def test_split_platform_zips(built_zips: list[Path]) -> None:
    names = {z.name for z in built_zips}
    for plat in ("linux_x64", "macos_arm64", "macos_x64", "windows_x64"):
        assert any(plat in n for n in names), (plat, names)


def test_zip_contents(built_zips: list[Path]) -> None:
    py = f"cp{sys.version_info.major}{sys.version_info.minor}"
    with zipfile.ZipFile(_linux_zip(built_zips)) as zf:
        names = zf.namelist()
    assert "blender_manifest.toml" in names
    assert "__init__.py" in names
    assert "stc_core/strokes/stroke.py" in names
    # Tests, benchmarks, tools and dev files stay out of the zip.
    for prefix in ("tests/", "bench/", "tools/", ".ci/", ".git/", "pyproject.toml", ".venv"):
        assert not any(n.startswith(prefix) for n in names), prefix
    wheels = [n for n in names if n.endswith(".whl")]
    # Only linux wheels in the linux zip, for both Python versions Blender uses.
    assert wheels and all("manylinux" in w for w in wheels), wheels
    assert any(py in w for w in wheels), (py, wheels)


def _is_registered() -> bool:
    return any(hasattr(bpy.types, name) for name in OUR_CLASSES)


def test_install_enable_disable_uninstall(built_zips: list[Path], user_dir: Path) -> None:
    bpy.ops.wm.read_homefile(use_empty=True)
    assert not _is_registered()
    zip_path = _linux_zip(built_zips)
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}
    repo_dir = Path(bpy.utils.user_resource("EXTENSIONS", path="user_default"))
    assert user_dir in repo_dir.parents, "extension went outside the temp user dir"
    assert (repo_dir / PKG_ID / "blender_manifest.toml").is_file()

    assert MODULE in bpy.context.preferences.addons
    assert MODULE in sys.modules
    for name in OUR_CLASSES:
        assert hasattr(bpy.types, name), name
    assert hasattr(bpy.ops.stc, "import_strokes")
    # Every operator and panel class of the installed package is registered.
    installed = sys.modules[MODULE]
    classes = [*installed.operators.CLASSES, *installed.panels.CLASSES]
    assert len(classes) >= 10
    assert all(cls.is_registered for cls in classes), [
        c.__name__ for c in classes if not c.is_registered
    ]
    assert hasattr(bpy.types.Scene, "stc")
    # The bundled scipy wheel was unpacked into the extensions' own site-packages.
    local = Path(bpy.utils.user_resource("EXTENSIONS", path=".local"))
    assert list(local.rglob("scipy/__init__.py")), f"no scipy under {local}"
    # The extension's preferences are keyed by its real package name.
    assert bpy.context.preferences.addons[MODULE].preferences is not None

    addon_utils.disable(MODULE, default_set=True)
    assert MODULE not in bpy.context.preferences.addons
    assert not _is_registered()
    assert not any(cls.is_registered for cls in classes)
    assert not hasattr(bpy.types.Scene, "stc")

    repo_index = next(
        i
        for i, r in enumerate(bpy.context.preferences.extensions.repos)
        if r.module == "user_default"
    )
    result = bpy.ops.extensions.package_uninstall(repo_index=repo_index, pkg_id=PKG_ID)
    assert result == {"FINISHED"}
    assert not (repo_dir / PKG_ID).exists()
    assert not _is_registered()
    assert MODULE not in bpy.context.preferences.addons
