#!/usr/bin/env python3
"""A bus of Feetech SCS smart servos behind a pseudo-terminal, written from
Feetech's public protocol description (Dynamixel 1.0 framing: FF FF id len
instr params.. sum, sum = ~(id+len+instr+params) & 0xFF; status FF FF id
len error params.. sum; SCS words high byte first), for tests/servo.rs.

  python3 scs_emulator.py --ids 1,2,3,4,7,11,12,13,14,17 [--speed 400] [--lag-ms 0]

Prints the slave side's path on stdout, then serves. Each servo has a
256-byte control table: torque enable at 40, goal position at 42 (then
goal time 44, goal speed 46 in ticks/s, 0 for --speed), present position at 56 (then present speed 58 in ticks/s with bit 15 the direction, load 60,
voltage 62, temperature 63). With torque on, present position moves toward
the goal at --speed ticks per second. With --lag-ms L the present position
and speed a read returns are the servo's L ms ago, as a real servo's
sensing and bus lag behind its motion (so a servo held where it was read
runs on past that reading, then comes back). Bad checksums are dropped, as
real servos do, and counted.

Commands on stdin, one per line (each answered on stdout with one JSON line):
  dump              {"servos": {id: {"goal":, "present":, "torque":}}, "bad_packets": n, "packets": n}
  mute ID           the servo stops answering
  unmute ID
  corrupt ID        its next reply carries a wrong checksum
  load ID VALUE     its present load (signed; bit 10 is the direction)
  quit
"""

import argparse
import json
import os
import select
import sys
import time
import tty


def word(v):
    return [(v >> 8) & 0xFF, v & 0xFF]


def read_word(b):
    return (b[0] << 8) | b[1]


def checksum(body):
    return (~sum(body)) & 0xFF


class Servo:
    def __init__(self, sid):
        self.id = sid
        self.table = bytearray(256)
        self.table[5] = sid
        self.present = 512.0
        self.table[42:44] = bytes(word(512))
        self.table[62] = 74   # 7.4 V
        self.table[63] = 31   # deg C
        self.t = time.monotonic()
        self.hist = [(self.t, 512.0, 0)]
        self.muted = False
        self.corrupt = False

    def goal(self):
        return read_word(self.table[42:44])

    def update(self, speed, lag=0.0):
        now = time.monotonic()
        dt, self.t = now - self.t, now
        v = 0.0
        if self.table[40]:
            g = self.goal()
            # The goal speed register (ticks/s, STS-style), else the top speed.
            own = read_word(self.table[46:48])
            step = (own if own > 0 else speed) * dt
            before = self.present
            if abs(g - self.present) <= step:
                self.present = float(g)
            else:
                self.present += step if g > self.present else -step
            # Present speed: what it moved since the last update, ticks/s,
            # bit 15 the direction.
            v = (self.present - before) / dt if dt > 0 else 0.0
        self.hist.append((now, self.present, v))
        # What a read returns: the newest state at least `lag` old.
        while len(self.hist) > 1 and self.hist[1][0] <= now - lag:
            self.hist.pop(0)
        _, p, sv = self.hist[0]
        if self.table[40]:
            mag = min(int(round(abs(sv))), 0x7FFF)
            self.table[58:60] = bytes(word(mag | (0x8000 if sv < 0 else 0)))
        self.table[56:58] = bytes(word(int(round(p))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ids", required=True)
    ap.add_argument("--speed", type=float, default=400.0)
    ap.add_argument("--lag-ms", type=float, default=0.0)
    a = ap.parse_args()
    servos = {int(i): Servo(int(i)) for i in a.ids.split(",")}
    master, slave = os.openpty()
    tty.setraw(slave)
    print(os.ttyname(slave), flush=True)
    buf = bytearray()
    stats = {"bad_packets": 0, "packets": 0}

    def reply(s, params):
        body = [s.id, len(params) + 2, 0] + list(params)
        c = checksum(body)
        if s.corrupt:
            c ^= 0x5A
            s.corrupt = False
        os.write(master, bytes([0xFF, 0xFF] + body + [c]))

    def handle(sid, instr, params):
        stats["packets"] += 1
        for s in servos.values():
            s.update(a.speed, a.lag_ms / 1e3)
        if instr == 0x83 and sid == 0xFE:  # SYNC WRITE: addr, n, (id, n bytes)*
            ad, n = params[0], params[1]
            rows = params[2:]
            for k in range(0, len(rows) - n, n + 1):
                s = servos.get(rows[k])
                if s is not None:
                    s.table[ad:ad + n] = bytes(rows[k + 1:k + 1 + n])
            return
        s = servos.get(sid)
        if s is None or s.muted:
            return
        if instr == 0x01:
            reply(s, [])
        elif instr == 0x02:
            ad, n = params[0], params[1]
            reply(s, s.table[ad:ad + n])
        elif instr == 0x03:
            ad = params[0]
            s.table[ad:ad + len(params) - 1] = bytes(params[1:])
            reply(s, [])

    def control(line):
        w = line.split()
        if not w:
            return True
        if w[0] == "quit":
            return False
        if w[0] == "dump":
            for s in servos.values():
                s.update(a.speed, a.lag_ms / 1e3)
            out = {"servos": {str(i): {"goal": s.goal(), "present": int(round(s.present)),
                                       "speed": read_word(s.table[46:48]),
                                       "torque": s.table[40]} for i, s in servos.items()}}
            out.update(stats)
        else:
            s = servos[int(w[1])]
            if w[0] == "mute":
                s.muted = True
            elif w[0] == "unmute":
                s.muted = False
            elif w[0] == "corrupt":
                s.corrupt = True
            elif w[0] == "load":
                v = int(w[2])
                raw = (abs(v) & 0x3FF) | (0x400 if v < 0 else 0)
                s.table[60:62] = bytes(word(raw))
            out = {"ok": w[0]}
        print(json.dumps(out), flush=True)
        return True

    def serve(timeout):
        """Handle what the bus sent within `timeout`; False when it closed."""
        r, _, _ = select.select([master], [], [], timeout)
        if not r:
            return True
        try:
            buf.extend(os.read(master, 4096))
        except OSError:
            return False
        while True:
            i = buf.find(b"\xff\xff")
            if i < 0:
                del buf[:max(0, len(buf) - 1)]
                break
            del buf[:i]
            if len(buf) < 4:
                break
            ln = buf[3]
            if len(buf) < 4 + ln:
                break
            pkt = bytes(buf[:4 + ln])
            del buf[:4 + ln]
            body = list(pkt[2:-1])
            if checksum(body) != pkt[-1]:
                stats["bad_packets"] += 1
                continue
            handle(body[0], body[2], body[3:])
        return True

    while True:
        r, _, _ = select.select([master, sys.stdin], [], [], 0.05)
        if master in r and not serve(0):
            return
        if sys.stdin in r:
            line = sys.stdin.readline()
            # What the bus sent before the command is handled first (a SYNC
            # WRITE has no reply, so the test cannot wait for one).
            t_end = time.monotonic() + 0.03
            while time.monotonic() < t_end:
                if not serve(0.01):
                    return
            if not line or not control(line):
                return

if __name__ == "__main__":
    main()
