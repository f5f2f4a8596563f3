#!/usr/bin/env python3
"""Reads an atp recording with the repository's Python package (`python/atp_mcap`) and checks it.

usage: atp_mcap_check.py RUN.mcap ATP_SUMMARY.json DUMP.json STEPS

- decodes every message of every channel with `atp_mcap.read`;
- checks that the md_out, coarse, md_bc and correction steps are 0..STEPS-1, each once, with non-decreasing
  times, and that each JSON copy `diag/<role>.json` says what its bincode `diag/<role>` says;
- checks that `atp_mcap.summary` equals the output of `atp summary` (ATP_SUMMARY.json) value for value;
- writes every bincode message (topic, envelope fields, body) to DUMP.json, every f64 as its IEEE bit
  pattern (an integer), for the Rust test to compare with its own decoding, field for field.
Prints one JSON line of counts; exit 0 when every check passes, 1 with the first failure otherwise.
"""
import json
import keyword
import struct
import sys

import numpy as np

import atp_mcap


def bits(x: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def plain(v):
    """A decoded value as JSON with f64 as bit patterns and the layout's field names."""
    if isinstance(v, np.ndarray):
        if v.dtype == np.float64:
            return v.view("<u8").tolist()
        return v.tolist()
    if isinstance(v, bool):
        return v
    if isinstance(v, float):
        return bits(v)
    if isinstance(v, (int, str)):
        return v
    if isinstance(v, list):
        return [plain(x) for x in v]
    if hasattr(v, "__dataclass_fields__"):
        out = {}
        for name in v.__dataclass_fields__:
            key = name[:-1] if name.endswith("_") and keyword.iskeyword(name[:-1]) else name
            out[key] = plain(getattr(v, name))
        return out
    raise TypeError(f"unexpected decoded value {type(v)}")


def same(a, b, path="summary"):
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{path}: keys differ: {sorted(set(a) ^ set(b))}"
        for k in a:
            r = same(a[k], b[k], f"{path}.{k}")
            if r:
                return r
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} values against {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            r = same(x, y, f"{path}[{i}]")
            if r:
                return r
        return None
    if a != b or type(a) is not type(b) and not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return f"{path}: atp summary says {a!r}, atp_mcap.summary says {b!r}"
    return None


def main() -> int:
    if len(sys.argv) != 5:
        print(__doc__, file=sys.stderr)
        return 2
    path, rust_summary, dump_path, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    dump = []
    by_topic = {}
    json_diag = 0
    last_diag = {}
    last_time = {}
    step_lists = {}
    for m in atp_mcap.read(path):
        by_topic[m.topic] = by_topic.get(m.topic, 0) + 1
        if m.encoding == "json" and not m.topic.startswith("diag/"):
            continue  # the Foxglove viz/* channels: tests/check_foxglove.py
        if m.encoding == "json":
            role = m.topic[len("diag/") : -len(".json")]
            d = last_diag.get(role)
            if d is None or (m.body["step"], m.body["compute_s"], m.body["wait_s"]) != (d.step, d.compute_s, d.wait_s):
                print(f"FAIL {m.topic}: {m.body} is not its bincode diag/{role} {d}")
                return 1
            json_diag += 1
            continue
        if m.topic.startswith("diag/"):
            last_diag[m.topic[len("diag/") :]] = m.body
        if m.topic in ("coarse", "md_bc", "md_out", "correction"):
            if m.time < last_time.get(m.topic, -np.inf):
                print(f"FAIL {m.topic} step {m.step}: time {m.time} before {last_time[m.topic]}")
                return 1
            last_time[m.topic] = m.time
            step_lists.setdefault(m.topic, []).append(m.step)
        dump.append(
            {
                "topic": m.topic,
                "step": m.step,
                "time": bits(m.time),
                "sender": m.sender,
                "run_id": m.run_id,
                "body": plain(m.body),
            }
        )
    # coarse, md_bc, md_out: particle steps 0..STEPS-1; correction also the initial one (0..STEPS).
    for t, n in (("coarse", steps), ("md_bc", steps), ("md_out", steps), ("correction", steps + 1)):
        got_steps = step_lists.get(t, [])
        if got_steps != list(range(n)):
            print(f"FAIL {t}: steps {got_steps[:5]}… ({len(got_steps)}), expected 0..{n - 1} in order")
            return 1
    # Times: coarse(n) at t_n = n·Δt, md_out(n) at t_{n+1} (Δt from setup/continuum).
    dt = next(d["body"]["dt"] for d in dump if d["topic"] == "setup/continuum")
    dt = struct.unpack("<d", struct.pack("<Q", dt))[0]
    for d in dump:
        k = {"coarse": 0, "md_out": 1}.get(d["topic"])
        if k is None:
            continue
        t = struct.unpack("<d", struct.pack("<Q", d["time"]))[0]
        if abs(t - (d["step"] + k) * dt) > 1e-12 * max(1.0, abs(t)):
            print(f"FAIL {d['topic']} step {d['step']}: time {t}, expected {(d['step'] + k) * dt}")
            return 1
    with open(rust_summary) as f:
        want = json.load(f)
    got = atp_mcap.summary(path)
    r = same(want, got)
    if r:
        print(f"FAIL {r}")
        return 1
    if got["steps"] != steps:
        print(f"FAIL summary steps {got['steps']}, expected {steps}")
        return 1
    with open(dump_path, "w") as f:
        json.dump(dump, f)
    print(json.dumps({"messages": len(dump) + json_diag, "bincode": len(dump), "json": json_diag, "by_topic": by_topic}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
