#!/usr/bin/env python3
"""Read an MCAP file with the Python `mcap` and `mcap-ros2-support` packages
(the peers of our reader) and print one JSON object: per topic its type, the
message count, and the first message decoded to plain values (byte arrays as
their length and first 16 bytes). Used by tests/recording.rs and tests/sim.rs
when AEROGRASP_PY names a Python with both packages:

    python3 -m venv /tmp/recvenv && /tmp/recvenv/bin/pip install mcap mcap-ros2-support
    AEROGRASP_PY=/tmp/recvenv/bin/python cargo test
"""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(v, key=""):
    if isinstance(v, (bytes, bytearray, memoryview)) or (isinstance(v, list) and key == "data"):
        b = bytes(v)
        return {"len": len(b), "head": list(b[:16])}
    if isinstance(v, list):
        return [plain(x) for x in v]
    if isinstance(v, (int, float, str, bool)) or v is None:
        return v
    slots = getattr(v, "__slots__", None)
    if slots:
        return {s: plain(getattr(v, s), s) for s in slots}
    return str(v)


def main():
    out = {"profile": None, "topics": {}}
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out["profile"] = reader.get_header().profile
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            t = out["topics"].setdefault(channel.topic, {"type": schema.name, "count": 0, "first": None, "log_times": []})
            t["count"] += 1
            t["log_times"].append(message.log_time)
            if t["first"] is None:
                p = plain(decoded)
                if isinstance(p, dict) and isinstance(p.get("data"), dict):
                    p["data_len"] = p["data"]["len"]
                    p["data_head"] = p["data"]["head"]
                t["first"] = p
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
