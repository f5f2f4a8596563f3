#!/usr/bin/env python3
"""Checks the Foxglove visual channels of a recording made with `output.viz_every = EVERY`.

usage: check_foxglove.py RUN.mcap EVERY SCHEMA.json LAYOUT.json OUT.png

- the channels `viz/atoms`, `viz/particles` have message encoding `json` and the schema
  `foxglove.SceneUpdate` (encoding `jsonschema`) whose data is SCHEMA.json, Foxglove's published schema;
- every message validates against it (`jsonschema`), and every key it uses is a property the schema
  declares (the schema allows unknown keys, which Foxglove would ignore silently);
- the spheres sit where the recording puts the atoms (x0 + u of setup/md, md_out) and the coarse-set
  particles (X + d of coarse), at steps 0, EVERY, 2·EVERY, …, colours in [0, 1];
- the layout file parses and every topic it names is in the recording;
- OUT.png: a matplotlib rendering of the last `viz/atoms` SceneUpdate (its spheres in their colours and
  the Γ_md lines) beside the last `viz/particles`, from the decoded JSON alone.
Prints one line of counts; exit 1 with the first failure.
"""
import json
import re
import sys

import jsonschema
import numpy as np
from mcap.reader import make_reader

import atp_mcap


def fail(msg):
    print(f"FAIL {msg}")
    sys.exit(1)


def undeclared(value, schema, path="$"):
    """Keys of `value` that `schema` does not declare (recursively), as paths."""
    out = []
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for k, v in value.items():
            if k not in props:
                out.append(f"{path}.{k}")
            else:
                out += undeclared(v, props[k], f"{path}.{k}")
    elif isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value[:3]):
            out += undeclared(v, schema["items"], f"{path}[{i}]")
    return out


def main():
    mcap_path, every, schema_path, layout_path, png = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
    schema_text = open(schema_path, "rb").read()
    schema = json.loads(schema_text)
    validator = jsonschema.validators.validator_for(schema)(schema)
    with open(mcap_path, "rb") as f:
        summary = make_reader(f).get_summary()
    viz_channels = {c.topic: c for c in summary.channels.values() if c.topic.startswith("viz/")}
    if sorted(viz_channels) != ["viz/atoms", "viz/particles"]:
        fail(f"viz channels {sorted(viz_channels)}")
    for c in viz_channels.values():
        s = summary.schemas[c.schema_id]
        if c.message_encoding != "json" or s.name != "foxglove.SceneUpdate" or s.encoding != "jsonschema":
            fail(f"{c.topic}: encoding {c.message_encoding}, schema {s.name} ({s.encoding})")
        if s.data != schema_text:
            fail(f"{c.topic}: the channel's schema is not Foxglove's SceneUpdate.json")

    rec = atp_mcap.Recording(mcap_path)
    setup = rec.topic("setup/md")[0].body
    dim = setup.dim
    outs = {m.step: m.body for m in rec.topic("md_out")}
    sc = rec.topic("setup/continuum")[0].body
    sb = rec.topic("setup/bridge")[0].body
    coarse = {m.step: m.body for m in rec.topic("coarse")}
    pad = lambda a: np.hstack([a, np.zeros((len(a), 3 - a.shape[1]))])
    x0 = pad(setup.x0.reshape(-1, dim))
    X = pad(sc.x.reshape(-1, sc.dim)[np.asarray(sb.coarse_set, dtype=int)])
    seen = {"viz/atoms": [], "viz/particles": []}
    last = {}
    for m in rec.messages:
        if not m.topic.startswith("viz/"):
            continue
        errors = sorted(validator.iter_errors(m.body), key=lambda e: e.path)
        if errors:
            fail(f"{m.topic} step {m.step}: {errors[0].message} at {list(errors[0].path)}")
        extra = undeclared(m.body, schema)
        if extra:
            fail(f"{m.topic} step {m.step}: keys the schema does not declare: {extra[:5]}")
        ent = m.body["entities"][0]
        spheres = ent["spheres"]
        pos = np.array([[s["pose"]["position"][k] for k in "xyz"] for s in spheres])
        col = np.array([[s["color"][k] for k in "rgba"] for s in spheres])
        if col.min() < 0 or col.max() > 1:
            fail(f"{m.topic} step {m.step}: colours outside [0, 1]")
        k = m.step
        if m.topic == "viz/atoms":
            u = setup.u0 if k == 0 else outs[k - 1].u
            want = x0 + pad(u.reshape(-1, dim))
            ids = ent["id"]
            if ids != "atoms" or not m.body["entities"][1]["lines"]:
                fail(f"viz/atoms step {k}: entities {[e['id'] for e in m.body['entities']]}")
        else:
            want = X + pad(coarse[k].d.reshape(-1, sc.dim))
        if pos.shape != want.shape or not np.array_equal(pos, want):
            fail(f"{m.topic} step {k}: sphere positions differ from the recording")
        seen[m.topic].append(k)
        last[m.topic] = (m.body, pos, col)
    steps = max(outs) + 1
    want_atoms = [k for k in range(steps + 1) if k % every == 0]
    want_particles = [k for k in sorted(coarse) if k % every == 0]
    if seen["viz/atoms"] != want_atoms or seen["viz/particles"] != want_particles:
        fail(f"viz steps {seen}, expected atoms {want_atoms}, particles {want_particles}")

    layout = json.load(open(layout_path))
    text = json.dumps(layout)
    named = set(re.findall(r'(viz/\w+|diag/\w+\.json)', text))
    topics = {m.topic for m in rec.messages}
    if not named or not named <= topics:
        fail(f"layout names {sorted(named - topics)} which the recording lacks")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    body, pos, col = last["viz/atoms"]
    a1.scatter(pos[:, 0], pos[:, 1], c=col, s=12)
    for ln in body["entities"][1]["lines"]:
        p = np.array([[q[k] for k in "xy"] for q in ln["points"]])
        if ln["type"] == 1:
            p = np.vstack([p, p[:1]])
        if ln["type"] == 2:
            for i in range(0, len(p) - 1, 2):
                a1.plot(p[i : i + 2, 0], p[i : i + 2, 1], color="tab:green")
        else:
            a1.plot(p[:, 0], p[:, 1], color="tab:green")
    meta = {d["key"]: d["value"] for d in body["entities"][0]["metadata"]}
    a1.set_title(f"viz/atoms step {meta['step']}: colour = {meta['colour']} (0 .. {float(meta['max']):.3g})")
    a1.set_aspect("equal")
    body, pos, col = last["viz/particles"]
    a2.scatter(pos[:, 0], pos[:, 1], c=col, s=25)
    meta = {d["key"]: d["value"] for d in body["entities"][0]["metadata"]}
    a2.set_title(f"viz/particles step {meta['step']}: colour = {meta['colour']}")
    a2.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    print(
        f"foxglove: {len(seen['viz/atoms'])} viz/atoms and {len(seen['viz/particles'])} viz/particles SceneUpdates valid against Foxglove's schema, "
        f"positions = recording, layout topics present; wrote {png}"
    )


if __name__ == "__main__":
    if len(sys.argv) != 6:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    main()
