#!/usr/bin/env python3
"""Reference dump of ../shared/data/bags/nav2_turtlebot.mcap made by the
Python `mcap` and `mcap-ros2-support` packages (not by our reader), for the
CDR decoding test in tests/recording.rs.

    python3 -m venv /tmp/recvenv && /tmp/recvenv/bin/pip install mcap mcap-ros2-support
    /tmp/recvenv/bin/python tests/ref/dump_nav2_bag.py > tests/ref/nav2_bag_dump.json

Per topic: the message count, then the messages in log-time order (every
/amcl_pose and /tf_static message, every 10th /odom and /tf message) with
their index in that order. Floats are written with Python's repr (round-trip
exact), so the test compares them with ==.
"""
import json
import os
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

HERE = os.path.dirname(os.path.abspath(__file__))
BAG = os.path.join(HERE, "..", "..", "..", "shared", "data", "bags", "nav2_turtlebot.mcap")
EVERY = {"/amcl_pose": 1, "/tf_static": 1, "/odom": 10, "/tf": 10}


def header(h):
    return {"sec": h.stamp.sec, "nanosec": h.stamp.nanosec, "frame_id": h.frame_id}


def pose(p):
    return {
        "position": [p.position.x, p.position.y, p.position.z],
        "orientation": [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
    }


def vec(v):
    return [v.x, v.y, v.z]


def transform(t):
    return {
        "header": header(t.header),
        "child_frame_id": t.child_frame_id,
        "translation": vec(t.transform.translation),
        "rotation": [t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w],
    }


def convert(topic, m):
    if topic == "/amcl_pose":
        return {"header": header(m.header), "pose": pose(m.pose.pose), "covariance": list(m.pose.covariance)}
    if topic == "/odom":
        return {
            "header": header(m.header),
            "child_frame_id": m.child_frame_id,
            "pose": pose(m.pose.pose),
            "pose_covariance": list(m.pose.covariance),
            "linear": vec(m.twist.twist.linear),
            "angular": vec(m.twist.twist.angular),
            "twist_covariance": list(m.twist.covariance),
        }
    return {"transforms": [transform(t) for t in m.transforms]}


def main():
    out = {"bag": "nav2_turtlebot.mcap", "topics": {}}
    counts = {}
    with open(BAG, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            t = channel.topic
            i = counts.get(t, 0)
            counts[t] = i + 1
            entry = out["topics"].setdefault(t, {"type": schema.name, "count": 0, "log_times": [], "messages": []})
            entry["log_times"].append(message.log_time)
            if i % EVERY.get(t, 10) == 0:
                m = convert(t, decoded)
                m["index"] = i
                m["log_time"] = message.log_time
                entry["messages"].append(m)
    for t, n in counts.items():
        out["topics"][t]["count"] = n
        lt = out["topics"][t].pop("log_times")
        out["topics"][t]["log_times_strictly_increasing"] = all(a < b for a, b in zip(lt, lt[1:]))
    json.dump(out, sys.stdout, indent=None, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
