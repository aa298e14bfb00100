#!/usr/bin/env python3
"""How the lockstep's speed grows with the people in the world (issue 24): the paper's scenario
(config/scenarios/follow_me.toml) with 0, 1, 2, 5, 10 and 20 walkers added, crossing in front of
the robot's start (in the camera's view and the laser's), 30 s simulated with
`moca sim --lockstep --duration 30` (recording on), ROUNDS (default 3) rounds alternating the
counts; prints each count's wall times and their median, a JSON line, and draws
benches/lockstep_walkers.svg. Run from the repository after `cargo build --release`:

    python3 benches/lockstep_walkers.py
"""
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOCA = os.path.join(ROOT, "target", "release", "moca")
COUNTS = [0, 1, 2, 5, 10, 20]
ROUNDS = int(os.environ.get("ROUNDS", "3"))


def scenario(n, base):
    """follow_me.toml with n walkers on lines across x = 5..9, 0.2 m apart in x, looped."""
    text = open(base).read()
    for k in range(n):
        x = 5.0 + 0.2 * k
        text += f"\n[[walker]]\npath = [[{x:.2f}, -3.0], [{x:.2f}, 3.0]]\nspeed = {0.5 + 0.02 * k:.2f}\nlooped = true\n"
    return text


def main():
    base = os.path.join(ROOT, "config", "scenarios", "follow_me.toml")
    walls = {n: [] for n in COUNTS}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(ROUNDS):
            for n in COUNTS:
                path = os.path.join(tmp, f"walkers_{n}.toml")
                with open(path, "w") as f:
                    f.write(scenario(n, base))
                out = subprocess.run(
                    [MOCA, "sim", "--lockstep", "--duration", "30", "--scenario", path, "--out",
                     os.path.join(tmp, f"run_{n}_{r}")],
                    capture_output=True, text=True, cwd=ROOT)
                m = re.search(r"simulated in ([0-9.]+) s", out.stdout)
                if not m:
                    sys.exit(f"{n} walkers: no wall time in the output:\n{out.stdout}\n{out.stderr}")
                walls[n].append(float(m.group(1)))
    med = {n: statistics.median(v) for n, v in walls.items()}
    for n in COUNTS:
        print(f"{n:>3} walkers: {' / '.join(f'{w:.2f}' for w in walls[n])} s -> median {med[n]:.2f} s "
              f"({30.0 / med[n]:.1f}x real time)")
    print(json.dumps({"lockstep_walkers": {"simulated_s": 30, "rounds": ROUNDS,
                                           "median_wall_s": {str(n): round(med[n], 3) for n in COUNTS}}}))
    # The plot: wall time per simulated second against the walkers.
    w, h, left, bottom, top, right = 520, 320, 70, 50, 30, 20
    hi = max(med.values()) / 30.0 * 1.15
    x = lambda n: left + n / 20.0 * (w - left - right)
    y = lambda v: h - bottom - v / hi * (h - bottom - top)
    s = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
         f'<rect width="{w}" height="{h}" fill="white"/>',
         f'<text x="{left}" y="18">Lockstep wall time per simulated second against the walkers (median of {ROUNDS})</text>']
    for n in COUNTS:
        s.append(f'<line x1="{x(n):.1f}" y1="{top}" x2="{x(n):.1f}" y2="{h - bottom}" stroke="#ddd"/>'
                 f'<text x="{x(n):.1f}" y="{h - bottom + 18}" text-anchor="middle">{n}</text>')
    steps = 5
    for k in range(steps + 1):
        v = hi * k / steps
        s.append(f'<line x1="{left}" y1="{y(v):.1f}" x2="{w - right}" y2="{y(v):.1f}" stroke="#ddd"/>'
                 f'<text x="{left - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v * 1000:.0f} ms</text>')
    pts = " ".join(f"{x(n):.1f},{y(med[n] / 30.0):.1f}" for n in COUNTS)
    s.append(f'<polyline points="{pts}" fill="none" stroke="#1f77b4" stroke-width="2"/>')
    s += [f'<circle cx="{x(n):.1f}" cy="{y(med[n] / 30.0):.1f}" r="3" fill="#1f77b4"/>' for n in COUNTS]
    s.append(f'<text x="{(left + w - right) / 2}" y="{h - 10}" text-anchor="middle">walkers</text>')
    s.append("</svg>")
    with open(os.path.join(ROOT, "benches", "lockstep_walkers.svg"), "w") as f:
        f.write("\n".join(s) + "\n")
    print("plot: benches/lockstep_walkers.svg")


if __name__ == "__main__":
    main()
