#!/usr/bin/env python3
"""Writes the follow-me suite's generated worlds, config/scenarios/follow_me_<variant>.toml,
from follow_me.toml: the same experiment on floors and people of the same kind, none tuned to
pass (`moca suite` runs them all; `config/README.md` lists them).

- mirrored: the layout mirrored across the x axis (the robot itself, its carriage and arm, not);
- rotated: the whole world turned by 2 rad about the origin, the robot's start included;
- tall, short: a worker of 1.95 m and of 1.55 m;
- heavy: a toolbox of 2.9 kg (the Panda carries 3 kg);
- worn_odometry: a worn base's odometry (2 % scale error, 0.01 rad/m yaw drift);
- poor_detection: three times the pixel noise, four times the dropout, five times the false
  positives of the default camera;
- no_look_back: a worker who walks on without waiting for the robot.

Run from anywhere: python3 config/scenarios/make_variants.py
"""
import copy
import math
import os
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))


def fmt(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = round(v, 4)
        return repr(r + 0.0)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    raise TypeError(v)


def is_tables(v):
    """Whether `v` is an array of tables."""
    return isinstance(v, list) and bool(v) and isinstance(v[0], dict)


def dump(doc, header):
    """A TOML text of `doc` (scalars, arrays, tables, arrays of tables two deep)."""
    lines = [f"# {line}" if line else "#" for line in header]

    def keys(t):
        for k, v in t.items():
            if not isinstance(v, dict) and not is_tables(v):
                lines.append(f"{k} = {fmt(v)}")

    def tables(path, items):
        for item in items:
            lines.append("")
            lines.append(f"[[{path}]]")
            keys(item)

    lines.append("")
    keys(doc)
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{k}]")
            keys(v)
            for kk, vv in v.items():
                if is_tables(vv):
                    tables(f"{k}.{kk}", vv)
        elif is_tables(v):
            tables(k, v)
    return "\n".join(lines) + "\n"


def transform_points(doc, point, angle):
    """Every world point of `doc` through `point`, every world heading through `angle`."""
    base = doc.setdefault("base", {})
    pose = base.get("initial_pose", [0.0, 0.0, 0.0])
    x, y = point(pose[0], pose[1])
    base["initial_pose"] = [x, y, angle(pose[2])]
    partner = doc["partner"]
    partner["start"] = list(point(*partner["start"]))
    partner["heading"] = angle(partner.get("heading", 0.0))
    for step in partner["step"]:
        if "to" in step:
            step["to"] = list(point(*step["to"]))
        if "target" in step:
            t = step["target"]
            step["target"] = [*point(t[0], t[1]), t[2]]
        if step["kind"] == "turn":
            step["heading"] = angle(step["heading"])
    tb = doc["toolbox"]["position"]
    doc["toolbox"]["position"] = [*point(tb[0], tb[1]), tb[2]]
    for o in doc.get("obstacle", []):
        o["center"] = list(point(*o["center"]))
        o["yaw"] = angle(o.get("yaw", 0.0))
    for w in doc.get("walker", []):
        w["path"] = [list(point(*p)) for p in w["path"]]


def mirrored(doc):
    transform_points(doc, lambda x, y: (x, -y), lambda a: -a)


def rotated(doc, by=2.0):
    c, s = math.cos(by), math.sin(by)
    transform_points(doc, lambda x, y: (c * x - s * y, s * x + c * y), lambda a: a + by)


def main():
    with open(os.path.join(HERE, "follow_me.toml"), "rb") as f:
        base = tomllib.load(f)
    variants = {
        "mirrored": (mirrored, "The layout mirrored across the x axis (the robot itself not)."),
        "rotated": (rotated, "The whole world turned by 2 rad about the origin, the robot's start included."),
        "tall": (lambda d: d["partner"].update(height=1.95), "A worker 1.95 m tall."),
        "short": (lambda d: d["partner"].update(height=1.55), "A worker 1.55 m tall."),
        "heavy": (lambda d: d["toolbox"].update(mass=2.9), "A toolbox of 2.9 kg (the Panda carries 3 kg)."),
        "worn_odometry": (
            lambda d: d["base"].update(odometry_scale_error=0.02, odometry_yaw_drift=0.01),
            "A worn base's odometry: 2 % scale error, 0.01 rad/m yaw drift.",
        ),
        "poor_detection": (
            lambda d: d.setdefault("camera", {}).update(pixel_noise=3.0, dropout=0.2, false_positive_rate=0.05),
            "Three times the pixel noise, four times the dropout, five times the false positives.",
        ),
        "no_look_back": (
            lambda d: d["partner"].update(step=[s for s in d["partner"]["step"] if s["kind"] != "wait_robot"]),
            "A worker who walks on without waiting for the robot.",
        ),
    }
    for name, (change, what) in variants.items():
        doc = copy.deepcopy(base)
        change(doc)
        doc["name"] = f"follow_me_{name}"
        header = [
            f"The paper's experiment (follow_me.toml), {name}: {what}",
            "Written by config/scenarios/make_variants.py; edit that, not this. Format: config/README.md.",
        ]
        path = os.path.join(HERE, f"follow_me_{name}.toml")
        with open(path, "w") as f:
            f.write(dump(doc, header))
        with open(path, "rb") as f:
            assert tomllib.load(f)["name"] == doc["name"]
        print(path)


if __name__ == "__main__":
    main()
