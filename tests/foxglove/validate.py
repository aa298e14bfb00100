"""Checks a moca recording.mcap with the official `mcap` reader and `jsonschema`: every message
of every channel validates against its channel's schema; the Foxglove schemas are the published
ones (the directory of @foxglove/schemas' JSON schemas given); the chunks are zstd; the scene is
there (the frame tree, the robot model, the world, the people, the laser, the map); log times
are on the wall clock; the metadata names the run.

Usage: validate.py RECORDING.mcap PUBLISHED_SCHEMA_DIR OUT.json [LAYOUT.json]
With a Foxglove layout, also checks that every topic and message path it names is in the
recording.
Writes what it found to OUT.json and exits non-zero with the reason on the first failure.
"""
import json
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import jsonschema
from mcap.reader import make_reader

recording, published_dir, out = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
layout = json.loads(Path(sys.argv[4]).read_text()) if len(sys.argv) > 4 else None


def rotate(q, v):
    """v turned by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z).
    ux = (y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0])
    uux = (y * ux[2] - z * ux[1], z * ux[0] - x * ux[2], x * ux[1] - y * ux[0])
    return tuple(v[i] + 2 * w * ux[i] + 2 * uux[i] for i in range(3))


def multiply(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def in_world(tree, frame):
    """The position of `frame`'s origin in `world`, through the transforms of `tree`."""
    p, q = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    while frame != "world":
        parent, t, r = tree[frame]
        # parent <- frame: p_parent = t + r p_frame.
        p = tuple(a + b for a, b in zip(t, rotate(r, p)))
        q = multiply(r, q)
        frame = parent
    return p


def fail(why):
    print(f"FAILED: {why}", file=sys.stderr)
    sys.exit(1)


with open(recording, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    if summary is None:
        fail("no summary section")
    compressions = {c.compression for c in summary.chunk_indexes}
    if compressions != {"zstd"}:
        fail(f"chunk compression {compressions}, not zstd")
    validators = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas[ch.schema_id]
        if ch.message_encoding != "json" or schema.encoding != "jsonschema":
            fail(f"{ch.topic}: {ch.message_encoding} / {schema.encoding}")
        doc = json.loads(schema.data)
        if schema.name.startswith("foxglove."):
            published = json.loads((published_dir / f"{schema.name.split('.', 1)[1]}.json").read_text())
            if doc != published:
                fail(f"{ch.topic}: schema {schema.name} differs from the published one")
        else:
            # Our own: strict, every property required and none other.
            if doc.get("additionalProperties") is not False:
                fail(f"{ch.topic}: its schema accepts other properties")
            if set(doc.get("required", [])) != set(doc["properties"]):
                fail(f"{ch.topic}: not every property is required")
        cls = jsonschema.validators.validator_for(doc)
        cls.check_schema(doc)
        validators[cid] = cls(doc)
    fields = {ch.topic: set(json.loads(summary.schemas[ch.schema_id].data).get("properties", {}))
              for ch in summary.channels.values()}
    counts = Counter()
    first, last = None, None
    frames, children, laser_beams, people_entities = set(), set(), 0, set()
    urdf = None
    tree, tcp_at, tcp_errors = {}, {}, []
    for schema, channel, message in reader.iter_messages():
        data = json.loads(message.data)
        errors = sorted(validators[channel.id].iter_errors(data), key=str)
        if errors:
            fail(f"{channel.topic} at {message.log_time}: {errors[0].message}")
        counts[channel.topic] += 1
        first = message.log_time if first is None else min(first, message.log_time)
        last = message.log_time if last is None else max(last, message.log_time)
        if schema.name == "foxglove.FrameTransforms":
            for t in data["transforms"]:
                frames.add(t["parent_frame_id"])
                children.add(t["child_frame_id"])
                tr, ro = t["translation"], t["rotation"]
                tree[t["child_frame_id"]] = (t["parent_frame_id"], (tr["x"], tr["y"], tr["z"]),
                                             (ro["x"], ro["y"], ro["z"], ro["w"]))
            if channel.topic == "/tf" and message.log_time in tcp_at:
                p = in_world(tree, "panda_hand_tcp")
                tcp_errors.append(max(abs(a - b) for a, b in zip(p, tcp_at[message.log_time])))
        elif channel.topic == "/sim/arm/tcp":
            tcp_at[message.log_time] = (data["tcp_x"], data["tcp_y"], data["tcp_z"])
        elif channel.topic == "/laser":
            laser_beams = max(laser_beams, len(data["ranges"]))
        elif channel.topic == "/scene/people":
            people_entities |= {e["id"] for e in data["entities"]}
        elif channel.topic == "/robot_description":
            urdf = data["data"]
    metadata = {}
    for m in reader.iter_metadata():
        metadata[m.name] = m.metadata
    attachments = [a.name for a in reader.iter_attachments()]

for topic in ["/tf", "/tf_static", "/scene/world", "/scene/people", "/scene/paths", "/laser", "/map",
              "/robot_description", "/moca/followme/state", "/moca/arm/ee_force"]:
    if counts[topic] == 0:
        fail(f"no message on {topic}")
if first < 1_600_000_000 * 10**9:
    fail(f"log times start at {first} ns: not the wall clock")
robot = ET.fromstring(urdf)
links = {l.get("name") for l in robot.iter("link")}
for frame in ["odom", "base_link", "panda_link0", "panda_link7", "panda_hand_tcp", "camera", "laser"]:
    if frame not in children:
        fail(f"no transform to {frame}")
for link in links:
    if link != "base_link" and link not in children:
        fail(f"the model's link {link} has no transform")
for key in ["scenario", "seed", "moca", "kernel", "scenario.toml", "config.toml", "epoch"]:
    if key not in metadata.get("moca", {}):
        fail(f"metadata has no {key}")
if "moca.urdf" not in attachments:
    fail("no URDF attachment")
# The frame tree puts the hand where the world's plant had it.
if len(tcp_errors) < 10 or max(tcp_errors) > 1e-3:
    fail(f"the TCP through the transforms is {max(tcp_errors, default=float('nan'))} m from the "
         f"recorded one ({len(tcp_errors)} instants)")
for entity in ["partner", "partner_tracked", "goal"]:
    if entity not in people_entities:
        fail(f"no {entity} in the people's scene")
named = []
if layout is not None:
    for panel, config in layout["configById"].items():
        for path in config.get("paths", []):
            try:
                float(path["value"])  # a number is a reference line
                continue
            except ValueError:
                pass
            topic, _, field = path["value"].partition(".")
            if field not in fields.get(topic, set()):
                fail(f"the layout's {panel} plots {path['value']}, which the recording does not have")
            named.append(path["value"])
        for topic in config.get("topics", {}):
            if topic not in fields:
                fail(f"the layout's {panel} shows {topic}, which the recording does not have")
            named.append(topic)
        for layer in config.get("layers", {}).values():
            if layer.get("sourceType") == "topic" and layer["topic"] not in fields:
                fail(f"the layout's {panel} loads the robot from {layer['topic']}, which is not recorded")
json.dump({
    "layout_named": named,
    "messages": sum(counts.values()),
    "topics": dict(counts),
    "frames": sorted(children),
    "links": sorted(links),
    "laser_beams": laser_beams,
    "people": sorted(people_entities),
    "seconds": (last - first) / 1e9,
    "tcp_error_max_m": max(tcp_errors),
    "tcp_instants": len(tcp_errors),
    "metadata": sorted(metadata.get("moca", {})),
}, open(out, "w"), indent=1)
