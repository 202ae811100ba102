"""Nothing in the core or the CLI uses the network: import and run with sockets blocked."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

BLOCK = (
    "import socket\n"
    "def _no(*a, **k):\n"
    "    raise OSError('network use is forbidden in Space-Time Sketch')\n"
    "socket.socket.connect = _no\n"
    "socket.socket.connect_ex = _no\n"
    "socket.create_connection = _no\n"
    "socket.getaddrinfo = _no\n"
)


def test_core_and_cli_with_sockets_blocked() -> None:
    code = BLOCK + (
        "import pkgutil, importlib, json, io, contextlib\n"
        "import space_time_sketch.stc_core as core\n"
        "for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):\n"
        "    importlib.import_module(info.name)\n"
        "from space_time_sketch.addon.batch import cli\n"
        "from space_time_sketch.stc_core.io._common import package_data_path\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        "    rc = cli.main(['inspect', str(package_data_path('strokes', 'keys.json'))])\n"
        "assert rc == 0, rc\n"
        "json.loads(buf.getvalue())\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("ok")
