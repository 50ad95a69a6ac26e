"""Trace blobs: float32 Cp and uint8 commands, compressed, round trip exactly."""

from __future__ import annotations

import numpy as np
import pytest

from learner.traces import encode_trace


def test___trace___round_trips() -> None:
    rng = np.random.default_rng(0)
    cp = rng.standard_normal((300, 16))
    commands = rng.integers(0, 2, (300, 4))
    blob = encode_trace(cp, commands, start_sample=7, level=6)
    assert blob.start_sample == 7 and (blob.n_samples, blob.n_channels) == (300, 16)
    assert np.array_equal(blob.cp_array(), cp.astype(np.float32))
    decoded = blob.commands_array()
    assert decoded is not None and np.array_equal(decoded, commands.astype(np.uint8))
    assert encode_trace(cp).commands_array() is None


def test___bad_shapes___are_rejected() -> None:
    with pytest.raises(ValueError, match="N x channels"):
        encode_trace(np.zeros(5))
    with pytest.raises(ValueError, match="commands must be 5 x 4"):
        encode_trace(np.zeros((5, 16)), np.zeros((5, 3), dtype=np.uint8))
