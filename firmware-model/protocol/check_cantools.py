#!/usr/bin/env python3
"""Decode frames emitted by the Rust codec with cantools and compare.

Usage: check_cantools.py SERVO_DBC FRAMES_JSON

FRAMES_JSON is a list of objects written by
firmware-model/tests/protocol_cantools.rs:

    {"message": "valve_command", "id": 528, "fd": false, "data": "0700d430000001",
     "signals": {"control_word": 7, "current_setpoint": 0.0125, ...}}

For every frame this checks, with the DBC loaded by cantools (strict):

* the id resolves to the named message and the length matches;
* cantools reads the message as CAN FD (the DBC's VFrameFormat) exactly
  when the Rust layout is an FD one (`"fd": true`);
* cantools decodes exactly the expected signals, each within half a raw
  count (one LSB after scaling) of the value the Rust side put in;
* cantools re-encodes its decoded values to the very bytes Rust emitted.

Exit status 0 when all frames agree, 1 otherwise, 2 when cantools is
missing (install it with `python3 -m pip install cantools`).
"""

import json
import sys


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import cantools
    except ImportError:
        print(
            "cantools is not installed: python3 -m pip install cantools",
            file=sys.stderr,
        )
        return 2

    db = cantools.database.load_file(argv[1], strict=True)
    with open(argv[2], encoding="utf-8") as f:
        frames = json.load(f)

    failures = []
    for n, fr in enumerate(frames):
        where = f"frame {n} ({fr['message']}, id {fr['id']:#05x})"
        data = bytes.fromhex(fr["data"])
        try:
            msg = db.get_message_by_frame_id(fr["id"])
        except KeyError:
            failures.append(f"{where}: id not in the DBC")
            continue
        if msg.name != fr["message"]:
            failures.append(f"{where}: cantools calls it {msg.name}")
            continue
        if msg.is_fd != fr["fd"]:
            failures.append(f"{where}: cantools is_fd {msg.is_fd}, Rust layout fd {fr['fd']}")
            continue
        if msg.length != len(data):
            failures.append(f"{where}: DBC length {msg.length}, frame has {len(data)}")
            continue
        decoded = msg.decode(data, decode_choices=False, scaling=True)
        expected = fr["signals"]
        if set(decoded) != set(expected):
            failures.append(
                f"{where}: signals {sorted(decoded)} != expected {sorted(expected)}"
            )
            continue
        for sig in msg.signals:
            got = decoded[sig.name]
            want = expected[sig.name]
            tol = abs(sig.scale) / 2 + 1e-9 * max(abs(want), 1.0)
            if abs(got - want) > tol:
                failures.append(
                    f"{where}: {sig.name} = {got} (cantools) vs {want} (Rust), "
                    f"off by {abs(got - want)} > {tol}"
                )
        again = msg.encode(decoded, scaling=True, strict=True)
        if bytes(again) != data:
            failures.append(
                f"{where}: cantools re-encodes {bytes(again).hex()} != Rust {data.hex()}"
            )

    for f in failures[:50]:
        print(f, file=sys.stderr)
    if failures:
        print(f"{len(failures)} mismatches in {len(frames)} frames", file=sys.stderr)
        return 1
    print(f"cantools {cantools.__version__}: {len(frames)} frames agree with {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
