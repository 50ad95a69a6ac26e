"""How fast the loop's codec refuses oversized requests, against fully unpacking the same bytes.

An `evaluate` of 200 000 rows (about 1 MB, under max_message_bytes) used to be unpacked and
validated row by row before the 256-row limit was checked; the codec now stops at the first
array header beyond the limit. Baseline (same run): ``msgpack.unpackb`` of the same bytes,
which the old decoder had to do first. Also the decode time of a normal 30-row law.

    python bench/protocol_decode.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import msgpack

from bench._laws import law_a
from protocol import codec
from protocol.errors import ErrorCode, ProtocolError
from protocol.messages import Evaluate


def _best_s(run: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - started)
    return best


def _refusal(data: bytes) -> ErrorCode | None:
    try:
        codec.decode_request(data)
    except ProtocolError as exc:
        return exc.code
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    law = {"instructions": [[0, 0, 0, 1]] * 200_000, "inputs": ["h7"]}
    oversized = codec.encode_map({"v": 1, "type": "evaluate", "id": 1, "eval_id": "e", "law": law})
    code = _refusal(oversized)
    assert code is ErrorCode.MESSAGE_TOO_LARGE, code
    refuse_s = _best_s(lambda: _refusal(oversized), args.repeats)
    unpack_s = _best_s(lambda: msgpack.unpackb(oversized, raw=False), args.repeats)
    normal = codec.encode(Evaluate(id=1, eval_id="e", law=law_a()))
    samples = []
    for _ in range(2000):
        started = time.perf_counter_ns()
        codec.decode_request(normal)
        samples.append(time.perf_counter_ns() - started)
    samples.sort()
    print(f"oversized_evaluate_bytes: {len(oversized)}")
    print(f"oversized_evaluate_refusal_ms: {refuse_s * 1e3:.3f}")
    print(f"oversized_evaluate_full_unpack_ms: {unpack_s * 1e3:.1f}")
    print(f"oversized_refusal_over_full_unpack: {refuse_s / unpack_s:.5f}")
    print(f"decode_request_p50_us_law_a: {samples[len(samples) // 2] / 1e3:.1f}")


if __name__ == "__main__":
    main()
