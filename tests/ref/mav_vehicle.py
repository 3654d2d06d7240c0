#!/usr/bin/env python3
"""A scripted MAVLink 2 vehicle for tests/mavlink.rs, on pymavlink (PyPI):
a point-mass autopilot that speaks like PX4 (offboard, custom main mode 6)
or ArduPilot copter (GUIDED, custom mode 4) over UDP on localhost.

  python3 mav_vehicle.py --autopilot px4|ardupilot

Prints its UDP port on stdout, then serves: HEARTBEAT at 1 Hz (armed flag,
custom mode), LOCAL_POSITION_NED and ATTITUDE_QUATERNION at 30 Hz,
EXTENDED_SYS_STATE at 5 Hz; COMMAND_LONG DO_SET_MODE, COMPONENT_ARM_DISARM,
NAV_TAKEOFF (ArduPilot) and NAV_LAND, each answered by COMMAND_ACK; PX4
refuses offboard unless set points have streamed in the last 0.5 s. It
follows SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) when armed in
the set-point mode, at most 4 m/s, and yaws to the set point's yaw at once;
it disarms once landed.

Commands on stdin, one per line, each answered with one JSON line:
  dump          state, and every message received (decoded by pymavlink)
  silence       stop sending anything (the link is lost)
  refuse-arm    deny the next arming
  push DX DY DZ move the vehicle by that much (NED, m): a gust, a drift
  estop-cmd pause|terminate   send COMMAND_LONG MAV_CMD_DO_PAUSE_CONTINUE (0)
                or MAV_CMD_DO_FLIGHTTERMINATION (1) to the companion (1, 191)
  rc N PWM      report RC channel N at PWM us (RC_CHANNELS at 10 Hz; the
                others 1500)
  quit
"""

import argparse
import json
import math
import os
import select
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    a = ap.parse_args()
    px4 = a.autopilot == "px4"
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1,
                                      dialect="ardupilotmega")
    port = conn.port.getsockname()[1]
    print(port, flush=True)
    m = conn.mav
    p = [0.0, 0.0, 0.0]  # NED
    v = [0.0, 0.0, 0.0]
    yaw = 0.0
    target = None        # NED position to fly to
    armed = False
    custom_mode = 0
    landing = False
    silent = False
    refuse_arm = False
    last_sp = -1e9
    log = {"setpoints": [], "commands": [], "heartbeats": [], "vision": [], "counts": {}}
    t0 = time.monotonic()
    nxt = {"hb": 0.0, "pos": 0.0, "ext": 0.0}
    t_prev = time.monotonic()
    setpoint_mode = (6 << 16) if px4 else 4
    rc = None  # [18 pulse widths] once an `rc` command set one
    nxt["rc"] = 0.0

    def ack(cmd, result):
        m.command_ack_send(cmd, result)

    while True:
        now = time.monotonic()
        dt, t_prev = now - t_prev, now
        # dynamics
        if armed and target is not None:
            for k in range(3):
                err = target[k] - p[k]
                v[k] = max(-4.0, min(4.0, 4.0 * err))
        else:
            v = [0.0, 0.0, 0.0]
        for k in range(3):
            p[k] += v[k] * dt
        if p[2] > 0.0:
            p[2] = 0.0
        if landing and p[2] > -0.02:
            armed, landing, target = False, False, None
        t = now - t0
        if not silent:
            if now >= nxt["hb"]:
                base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                if armed:
                    base |= mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                ap_id = mavutil.mavlink.MAV_AUTOPILOT_PX4 if px4 else mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                m.heartbeat_send(mavutil.mavlink.MAV_TYPE_HEXAROTOR, ap_id, base, custom_mode,
                                 mavutil.mavlink.MAV_STATE_ACTIVE)
                nxt["hb"] = now + 1.0
            if now >= nxt["pos"]:
                ms = int(t * 1000)
                m.local_position_ned_send(ms, p[0], p[1], p[2], v[0], v[1], v[2])
                m.attitude_quaternion_send(ms, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), 0.0, 0.0, 0.0)
                nxt["pos"] = now + 1.0 / 30
            if rc is not None and now >= nxt["rc"]:
                m.rc_channels_send(int(t * 1000), 18, *rc, 255)
                nxt["rc"] = now + 0.1
            if now >= nxt["ext"]:
                landed = (mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND if p[2] > -0.02
                          else mavutil.mavlink.MAV_LANDED_STATE_IN_AIR)
                m.extended_sys_state_send(0, landed)
                nxt["ext"] = now + 0.2
        r, _, _ = select.select([conn.port, sys.stdin], [], [], 0.005)
        if sys.stdin in r:
            line = sys.stdin.readline().split()
            if not line or line[0] == "quit":
                return
            if line[0] == "dump":
                out = {"armed": armed, "custom_mode": custom_mode, "position_ned": p, "yaw_ned": yaw}
                out.update(log)
                print(json.dumps(out), flush=True)
            elif line[0] == "silence":
                silent = True
                print(json.dumps({"ok": "silence"}), flush=True)
            elif line[0] == "push":
                for k in range(3):
                    p[k] += float(line[1 + k])
                    if target is not None:
                        target[k] += float(line[1 + k])
                print(json.dumps({"ok": "push"}), flush=True)
            elif line[0] == "estop-cmd":
                A = mavutil.mavlink
                cmd, p1 = ((A.MAV_CMD_DO_PAUSE_CONTINUE, 0.0) if line[1] == "pause"
                           else (A.MAV_CMD_DO_FLIGHTTERMINATION, 1.0))
                m.command_long_send(1, 191, cmd, 0, p1, 0, 0, 0, 0, 0, 0)
                print(json.dumps({"ok": "estop-cmd"}), flush=True)
            elif line[0] == "rc":
                rc = [1500] * 18
                rc[int(line[1]) - 1] = int(line[2])
                print(json.dumps({"ok": "rc"}), flush=True)
            elif line[0] == "refuse-arm":
                refuse_arm = True
                print(json.dumps({"ok": "refuse-arm"}), flush=True)
        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            ty = msg.get_type()
            if ty == "BAD_DATA":
                log["counts"]["BAD_DATA"] = log["counts"].get("BAD_DATA", 0) + 1
                continue
            log["counts"][ty] = log["counts"].get(ty, 0) + 1
            if silent:
                continue
            if ty == "HEARTBEAT":
                log["heartbeats"].append({"type": msg.type, "autopilot": msg.autopilot,
                                          "src": [msg.get_srcSystem(), msg.get_srcComponent()]})
                del log["heartbeats"][:-5]
            elif ty == "SET_POSITION_TARGET_LOCAL_NED":
                last_sp = now
                log["setpoints"].append({"t": now - t0, "frame": msg.coordinate_frame, "type_mask": msg.type_mask,
                                         "x": msg.x, "y": msg.y, "z": msg.z, "vx": msg.vx, "vy": msg.vy,
                                         "vz": msg.vz, "yaw": msg.yaw, "target": [msg.target_system,
                                                                                   msg.target_component]})
                del log["setpoints"][:-400]
                if armed and custom_mode == setpoint_mode and not landing:
                    target = [msg.x, msg.y, msg.z]
                    yaw = msg.yaw
            elif ty == "COMMAND_ACK":
                log.setdefault("acks", []).append({"command": msg.command, "result": msg.result})
            elif ty == "VISION_POSITION_ESTIMATE":
                log["vision"].append({"x": msg.x, "y": msg.y, "z": msg.z, "roll": msg.roll,
                                      "pitch": msg.pitch, "yaw": msg.yaw, "usec": msg.usec})
            elif ty == "COMMAND_LONG":
                c = msg.command
                log["commands"].append({"command": c, "params": [msg.param1, msg.param2, msg.param3, msg.param4,
                                                                 msg.param5, msg.param6, msg.param7],
                                        "target": [msg.target_system, msg.target_component]})
                A = mavutil.mavlink
                if c == A.MAV_CMD_DO_SET_MODE:
                    mode = (int(msg.param2) << 16) if px4 else int(msg.param2)
                    if px4 and mode == setpoint_mode and now - last_sp > 0.5:
                        ack(c, A.MAV_RESULT_TEMPORARILY_REJECTED)
                    else:
                        custom_mode = mode
                        ack(c, A.MAV_RESULT_ACCEPTED)
                elif c == A.MAV_CMD_COMPONENT_ARM_DISARM:
                    if msg.param1 == 1 and refuse_arm:
                        refuse_arm = False
                        ack(c, A.MAV_RESULT_DENIED)
                    else:
                        armed = msg.param1 == 1
                        ack(c, A.MAV_RESULT_ACCEPTED)
                elif c == A.MAV_CMD_NAV_TAKEOFF and not px4:
                    if armed and custom_mode == setpoint_mode:
                        target = [p[0], p[1], -msg.param7]
                        ack(c, A.MAV_RESULT_ACCEPTED)
                    else:
                        ack(c, A.MAV_RESULT_DENIED)
                elif c == A.MAV_CMD_NAV_LAND:
                    landing = True
                    target = [p[0], p[1], 0.0]
                    ack(c, A.MAV_RESULT_ACCEPTED)
                else:
                    ack(c, A.MAV_RESULT_UNSUPPORTED)


if __name__ == "__main__":
    main()
