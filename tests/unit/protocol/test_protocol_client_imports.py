"""The test client of tests/protocol_client knows the protocol from docs/protocol.md only: no lgpc import."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CLIENT_DIR = Path(__file__).resolve().parents[2] / "protocol_client"
LGPC_PACKAGES = {"protocol", "rt_loop", "learner", "hw_drivers", "sim_plant", "tests", "bench"}
ALLOWED_THIRD_PARTY = {"zmq", "msgpack"}


def _imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                names.add(".")
            elif node.module is not None:
                names.add(node.module.split(".")[0])
    return names


def test___client_sources___import_only_stdlib_pyzmq_and_msgpack() -> None:
    sources = sorted(CLIENT_DIR.glob("*.py"))
    assert CLIENT_DIR / "client.py" in sources
    for path in sources:
        imported = _imported_top_levels(path)
        foreign = imported - set(sys.stdlib_module_names) - ALLOWED_THIRD_PARTY - {"__future__"}
        assert not foreign, f"{path.name} imports {sorted(foreign)}; it may use only pyzmq, msgpack, stdlib"


def test___client_imported_alone___loads_no_lgpc_module() -> None:
    probe = (
        "import sys; sys.path.insert(0, sys.argv[1]); import client; "
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(LGPC_PACKAGES)!r}))"
    )
    done = subprocess.run(
        [sys.executable, "-I", "-c", probe, str(CLIENT_DIR)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test___import_checker___sees_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import zmq\nfrom protocol.messages import Hello\nfrom . import sibling\n")
    assert _imported_top_levels(bad) == {"zmq", "protocol", "."}
