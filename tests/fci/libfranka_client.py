"""Drives a virtual Panda (`moca fci serve`) with the real libfranka 0.9.2 (PyPI panda-python
1.1.1), as a user drives the robot, and writes what it saw as JSON for tests/fci.rs to judge.

usage: libfranka_client.py ADDRESS OUT.json

Phases: read_once; a 1 kHz torque loop of 5 s (2 s of zero torque: the robot holds the arm
against gravity; then a torque on joint 1 with the other joints held by a PD, then braking),
logging every state; commands withheld for 50 ms (the library's own error); recovery; a short
torque loop after it; the hand's grasps.
"""
import json
import sys
import time

import panda_py.libfranka as lf

address, out_path = sys.argv[1], sys.argv[2]
out = {}

robot = lf.Robot(address)
out["server_version"] = robot.server_version()
s = robot.read_once()
out["read_once"] = {"q": list(s.q), "mode": str(s.robot_mode), "time_ms": s.time.to_msec()}

# The torque loop: zero, then joint 1 pushed with the others held, then braked.
HOLD_K = [0.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]
HOLD_D = [0.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0]
PUSH_NM = 1.5
log = []
q0 = list(s.q)
count = [0]


def torque_loop(state, dt):
    k = count[0]
    count[0] += 1
    t = k / 1000.0
    tau = [0.0] * 7
    if t >= 2.0:
        for i in range(1, 7):
            tau[i] = HOLD_K[i] * (q0[i] - state.q[i]) - HOLD_D[i] * state.dq[i]
        if t < 2.5:
            tau[0] = PUSH_NM
        else:
            tau[0] = -8.0 * state.dq[0]
    log.append([state.time.to_msec(), list(state.q), list(state.dq), list(state.tau_J_d),
                state.control_command_success_rate])
    cmd = lf.Torques(tau)
    if t >= 5.0:
        cmd.motion_finished = True
    return cmd


t0 = time.monotonic()
robot.control(torque_loop)
out["torque_loop"] = {"cycles": count[0], "wall_s": time.monotonic() - t0, "push_nm": PUSH_NM,
                      "log": log}

# Commands withheld: the callback stalls for 50 ms once.
stalled = [0]


def stalling_loop(state, dt):
    stalled[0] += 1
    if stalled[0] == 200:
        time.sleep(0.05)
    return lf.Torques([0.0] * 7)


try:
    robot.control(stalling_loop)
    out["withheld"] = {"error": None}
except Exception as e:  # libfranka's ControlException
    out["withheld"] = {"error": str(e), "type": type(e).__name__}
out["after_withheld_mode"] = str(robot.read_once().robot_mode)

robot.automatic_error_recovery()
s = robot.read_once()
out["after_recovery"] = {"mode": str(s.robot_mode), "errors": str(s.current_errors)}

again = [0]


def short_loop(state, dt):
    again[0] += 1
    cmd = lf.Torques([0.0] * 7)
    if again[0] >= 500:
        cmd.motion_finished = True
    return cmd


robot.control(short_loop)
out["after_recovery"]["cycles"] = again[0]
out["last_rate"] = robot.read_once().control_command_success_rate

hand = lf.Gripper(address)
out["hand"] = {
    "version": hand.server_version(),
    "homing": hand.homing(),
    "grasp_object": hand.grasp(0.03, 0.1, 20.0, 0.005, 0.005),
    "grasped_width": hand.read_once().width,
    "is_grasped": hand.read_once().is_grasped,
    "open": hand.move(0.08, 0.1),
    "grasp_wrong_width": hand.grasp(0.05, 0.1, 20.0, 0.005, 0.005),
}

with open(out_path, "w") as f:
    json.dump(out, f)
