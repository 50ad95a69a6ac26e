"""CURVE key pairs for remote loops (``lgpc keys``) and reading them back for the clients' options.

A key pair is two ``zmq.auth`` certificate files: ``NAME.key`` (public, give it to the
other side) and ``NAME.key_secret`` (both keys, readable by its owner only). The loop uses
its secret file (``curve_secret_key_file``); a client uses the loop's public file
(``--server-key``) and, optionally, its own secret file (``--client-key``), so that a loop
with an allow-list of client keys can recognise it.
"""

from __future__ import annotations

import os
from pathlib import Path

from learner.errors import ConfigError


def create_key_pair(folder: str | Path, name: str) -> tuple[Path, Path]:
    """Write ``NAME.key`` and ``NAME.key_secret`` (mode 0600) into ``folder``; never overwrite."""
    import zmq.auth

    root = Path(folder)
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise ConfigError(f"key name {name!r}: give a plain file name such as rig-a or learner")
    if not root.is_dir():
        raise ConfigError(f"folder {str(root)!r} does not exist; create it (mode 0700) first")
    public, secret = root / f"{name}.key", root / f"{name}.key_secret"
    existing = [str(p) for p in (public, secret) if p.exists()]
    if existing:
        raise ConfigError(
            f"{', '.join(existing)} exists; remove it or choose another name (keys are never overwritten)"
        )
    old = os.umask(0o077)
    try:
        made_public, made_secret = zmq.auth.create_certificates(str(root), name)
    finally:
        os.umask(old)
    os.chmod(made_secret, 0o600)
    os.chmod(made_public, 0o644)
    return Path(made_public), Path(made_secret)


def read_public_key(path: str | Path, option: str = "--server-key") -> bytes:
    """The public key of a certificate file (``.key`` or ``.key_secret``)."""
    import zmq.auth

    try:
        public, _ = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"{option} {path}: not a CURVE certificate ({exc}); make one with `lgpc keys`"
        ) from None
    return bytes(public)


def read_key_pair(path: str | Path, option: str = "--client-key") -> tuple[bytes, bytes]:
    """(public, secret) of a ``.key_secret`` certificate file."""
    import zmq.auth

    try:
        public, secret = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"{option} {path}: not a CURVE certificate ({exc}); make one with `lgpc keys`"
        ) from None
    if secret is None:
        raise ConfigError(f"{option} {path} holds no secret key; give the .key_secret file of the pair")
    return bytes(public), bytes(secret)


def _not_a_key(option: str, path: str | Path, exc: Exception) -> str:
    return f"{option} {path}: not a CURVE certificate ({exc}); make one with `lgpc keys`"
