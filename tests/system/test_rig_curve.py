"""CURVE on loopback: lgpc keys, a loop with a secret key, rig and learn with it; other keys get nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from learner.cli import main
from tests.system.loop_process import loop_process

pytestmark = pytest.mark.system

TINY = """
[evolution]
population = 8
tournament = 3
[timeline]
settle_s = 0.05
window_s = 0.5
baseline_window_s = 0.5  # shorter than traces.short_s (1 s): the loop gets the window
rest_s = 0.0
[refinements]
reevaluate_top = 1
reevaluations = 1
pre_evaluation = false
[stopping]
generations = 1
"""


def test___curve_loop___answers_only_clients_with_its_public_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    keys = tmp_path / "keys"
    keys.mkdir()
    assert main(["keys", "rig-a", "--dir", str(keys)]) == 0
    assert main(["keys", "learner", "--dir", str(keys)]) == 0
    assert main(["keys", "other", "--dir", str(keys)]) == 0
    capsys.readouterr()
    secret = keys / "rig-a.key_secret"
    assert secret.stat().st_mode & 0o077 == 0, "the secret key is the owner's only"
    with loop_process(tmp_path, "--unpaced", "--set", f"curve_secret_key_file={secret}") as loop:
        good = ["--loop", loop.endpoint, "--server-key", str(keys / "rig-a.key")]
        assert main(["rig", "status", *good, "--client-key", str(keys / "learner.key_secret")]) == 0
        assert "IDLE" in capsys.readouterr().out
        for wrong in ([], ["--server-key", str(keys / "other.key")]):
            status = main(["rig", "status", "--loop", loop.endpoint, "--timeout", "0.5", *wrong])
            err = capsys.readouterr().err
            assert status == 2 and f"no answer from {loop.endpoint} within 0.5 s" in err
        config = tmp_path / "c.toml"
        config.write_text(TINY)
        store = tmp_path / "s.sqlite"
        argv = ["learn", *good, "--client-key", str(keys / "learner.key_secret"), "--preset", "SIMFF"]
        argv += ["--config", str(config), "--store", str(store), "--no-progress", "--no-render"]
        assert main(argv) == 0, capsys.readouterr().err
        assert "reached 1 generations" in capsys.readouterr().out


def test___bad_key_files___one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bogus = tmp_path / "x.key"
    bogus.write_text("not a certificate\n")
    status = main(["rig", "status", "--server-key", str(bogus), "--loop", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert status == 2 and "not a CURVE certificate" in err and len(err.strip().splitlines()) == 1
    keys = tmp_path / "k"
    keys.mkdir()
    main(["keys", "a", "--dir", str(keys)])
    capsys.readouterr()
    status = main(
        [
            "rig",
            "status",
            "--server-key",
            str(keys / "a.key"),
            "--client-key",
            str(keys / "a.key"),
            "--loop",
            "tcp://127.0.0.1:9",
        ]
    )
    assert status == 2 and "holds no secret key" in capsys.readouterr().err
    assert (
        main(["rig", "status", "--client-key", str(keys / "a.key_secret"), "--loop", "tcp://127.0.0.1:9"])
        == 2
    )
    assert "--client-key needs --server-key" in capsys.readouterr().err
    assert main(["keys", "../evil", "--dir", str(keys)]) == 2
    assert "plain file name" in capsys.readouterr().err


def test___allow_list___only_listed_client_keys_get_answers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    keys = tmp_path / "keys"
    allowed = tmp_path / "allowed"
    keys.mkdir()
    allowed.mkdir()
    for name in ("rig-a", "learner", "other"):
        assert main(["keys", name, "--dir", str(keys)]) == 0
    capsys.readouterr()
    (allowed / "learner.key").write_bytes((keys / "learner.key").read_bytes())
    curve = ["--set", f"curve_secret_key_file={keys / 'rig-a.key_secret'}"]
    curve += ["--set", f"curve_allowed_clients_dir={allowed}"]
    with loop_process(tmp_path, "--unpaced", *curve) as loop:
        server = ["--loop", loop.endpoint, "--server-key", str(keys / "rig-a.key")]
        assert main(["rig", "status", *server, "--client-key", str(keys / "learner.key_secret")]) == 0
        assert "IDLE" in capsys.readouterr().out
        for wrong in (["--client-key", str(keys / "other.key_secret")], []):
            status = main(["rig", "status", *server, "--timeout", "0.5", *wrong])
            err = capsys.readouterr().err
            assert status == 2 and f"no answer from {loop.endpoint} within 0.5 s" in err
        config = tmp_path / "c.toml"
        config.write_text(TINY)
        argv = ["learn", *server, "--client-key", str(keys / "learner.key_secret"), "--preset", "SIMFF"]
        argv += [
            "--config",
            str(config),
            "--store",
            str(tmp_path / "s.sqlite"),
            "--no-progress",
            "--no-render",
        ]
        assert main(argv) == 0, capsys.readouterr().err  # its heartbeat socket uses the same key pair
        assert "reached 1 generations" in capsys.readouterr().out


def test___allow_list_without_keys___loop_refuses_to_start(tmp_path: Path) -> None:
    import subprocess
    import sys

    empty = tmp_path / "empty"
    empty.mkdir()
    base = [sys.executable, "-m", "rt_loop", "loop", "--daq", "sim", "--print-config"]
    secret = tmp_path / "rig.key_secret"
    runs = {
        "holds no NAME.key certificate": ["--set", f"curve_allowed_clients_dir={empty}"],
        "is not a directory": ["--set", f"curve_allowed_clients_dir={tmp_path / 'missing'}"],
    }
    for expected, extra in runs.items():
        done = subprocess.run(
            [*base, "--set", f"curve_secret_key_file={secret}", *extra],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2 and expected in done.stderr, done.stderr
    done = subprocess.run(
        [*base, "--set", f"curve_allowed_clients_dir={empty}"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and "needs curve_secret_key_file" in done.stderr, done.stderr
