"""The loop's CURVE client allow-list: only clients whose public key is in a folder get an answer.

The folder holds ``zmq.auth`` public certificates (``NAME.key``, as ``lgpc keys NAME`` writes
them). A ZAP handler (``zmq.auth.ThreadAuthenticator``) on the companion's context refuses
the CURVE handshake of any other key, so such a client gets nothing at all.
"""

from __future__ import annotations

from pathlib import Path

import zmq
from zmq.auth.thread import ThreadAuthenticator


def allowed_client_keys(folder: Path) -> list[Path]:
    """The public certificates in ``folder``; ValueError (one line, what to do) if there are none."""
    if not folder.is_dir():
        raise ValueError(
            f"curve_allowed_clients_dir {folder} is not a directory; create it and copy each client's "
            "NAME.key (from `lgpc keys NAME`) into it"
        )
    keys = sorted(folder.glob("*.key"))
    if not keys:
        raise ValueError(
            f"curve_allowed_clients_dir {folder} holds no NAME.key certificate; copy each client's "
            "public key (from `lgpc keys NAME`) into it, or drop the key to accept any client"
        )
    return keys


def start_allow_list(context: zmq.Context[zmq.Socket[bytes]], folder: Path) -> ThreadAuthenticator:
    """Start a ZAP handler on ``context`` that accepts CURVE clients with a key in ``folder`` only."""
    allowed_client_keys(folder)
    authenticator = ThreadAuthenticator(context)
    authenticator.start()
    authenticator.configure_curve(domain="*", location=str(folder))
    return authenticator


__all__ = ["allowed_client_keys", "start_allow_list"]
