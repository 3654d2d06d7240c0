#!/usr/bin/env python3
"""Write ROS recordings "as other software writes them" from a recording of
our own, for the foreign-bag tests: the bags in tests/ref/foreign/ are made
by this script with the Python package `rosbags` 0.11.9 (Ternaris), not by
our writer, and read back here with rosbags' AnyReader.

Source recordings (aerograsp sim-record, release build):

    aerograsp sim-record --mesh datasets/ycb_035_power_drill.stl \
        --trajectory front:1.0 --duration 2 --seed 3 --fps 15 --out /tmp/src_a.mcap
    aerograsp sim-record --mesh datasets/ycb_051_large_clamp.stl \
        --trajectory front:1.0 --duration 4 --seed 5 --fps 15 \
        --uav-oscillation 0.04,0.8 --out /tmp/src_b.mcap

(src_a: 30 frames 640x480 at 15 Hz, mocap at 120 Hz; src_b: 60 frames of the
large clamp with more UAV motion, for the clock and rigid-body offsets bag.) The script runs these itself when
the files are missing (binary from --aerograsp or $AEROGRASP).

Environment:

    python3 -m venv /tmp/rosbags-venv
    /tmp/rosbags-venv/bin/pip install rosbags==0.11.9 numpy mcap==1.6.0 \
        mcap-ros2-support==0.6.0 pillow
    /tmp/rosbags-venv/bin/python tests/ref/make_foreign_bags.py

The source is read with `mcap` + `mcap_ros2` (not with rosbags, not with our
reader) and written with rosbags. Every output but offsets/ (640x480) is decimated to 320x240:
colour = 2x2 box average (integer, round half up), depth = top-left sample of
each 2x2 block (depths are never blended), K' = fx/2, fy/2,
cx' = (cx + 0.5)/2 - 0.5, cy' likewise.

Ground truth of the source: camera_from_object(t) = (world_from_body(t) *
body_from_camera)^-1 * world_from_object(t), with the mocap samples at the
camera stamps (camera stamps coincide with every 8th 120 Hz sample). Every
bag keeps it exactly: whatever frames are introduced, the TF chain composed
in that bag gives the source's camera_from_object to < 1e-9 (checked below
at every camera stamp that has a mocap sample in the bag).

Bags written (all rosbag2 ones: metadata.yaml version 9 + one MCAP file,
zstd chunk compression = rosbags CompressionMode.STORAGE; log time = header
stamp everywhere):

1. realsense_ros2/ (from src_a), realsense-ros 4.x names:
   /camera/camera/color/image_raw/compressed  sensor_msgs/CompressedImage,
       JPEG q90, format "rgb8; jpeg compressed bgr8"
   /camera/camera/aligned_depth_to_color/image_raw/compressedDepth
       sensor_msgs/CompressedImage, format "16UC1; compressedDepth png":
       12-byte ConfigHeader (int32 format=0, float32 depthQuantA=0,
       float32 depthQuantB=0, little endian) + 16-bit grey PNG (mm)
   /camera/camera/color/camera_info, /camera/camera/aligned_depth_to_color/
       camera_info  sensor_msgs/CameraInfo (plumb_bob, D = 5 zeros)
   images: frame_id camera_color_optical_frame
   /tf_static tf2_msgs/TFMessage, transient local, two messages (one from the
       "robot": base_link -> camera_link; one from the camera node:
       camera_link -> camera_depth_frame -> camera_depth_optical_frame,
       camera_link -> camera_color_frame -> camera_color_optical_frame).
       base_link = the source's `body`.
   /mocap/uav/odom, /mocap/drill/odom  nav_msgs/Odometry at 10 Hz (every 12th
       120 Hz sample), frame world, child base_link / drill, zero twist.
2. azure_kinect/ (from src_a), Azure Kinect ROS driver names:
   /rgb/image_raw bgra8, /depth_to_rgb/image_raw 16UC1 mm (frame_id
   rgb_camera_link, optical axes), both really distorted with OpenCV's
   rational_polynomial model, /rgb/camera_info and /depth_to_rgb/camera_info
   (rational_polynomial, 8 coefficients), /tf_static camera_base ->
   rgb_camera_link, /rigid_bodies mocap4r2_msgs/RigidBodies at 120 Hz
   (frame_id "map", as the mocap4r2 OptiTrack driver writes; bodies "uav" =
   the camera_base frame, "drill" = the mesh frame; markers empty).
3. tum_ros1.bag (from src_a), ROS 1 bag v2.0, lz4 chunks, TUM RGB-D names:
   /camera/rgb/image_color rgb8, /camera/depth/image 32FC1 metres (NaN = no
   depth), /camera/rgb/camera_info (plumb_bob zeros), frame_id
   /openni_rgb_optical_frame; /tf tf2_msgs/TFMessage: /world -> /kinect and
   /world -> /drill at 120 Hz (one connection, callerid /mocap), /kinect ->
   /openni_rgb_optical_frame at 30 Hz (second connection on /tf, callerid
   /kinect_link_broadcaster). No /tf_static.
4. offsets/ (from src_b): as 1 (compressed images, realsense names and TF),
   but mocap as geometry_msgs/PoseStamped at 120 Hz on /mocap/uav/pose and
   /mocap/drill/pose with two known errors, written to offsets/offsets.json:
   (a) mocap clock ahead by 40 ms: stamp (and log time) = true time + 0.040 s;
   (b) the drill's rigid body is not the mesh frame: published pose =
   world_from_marker = world_from_mesh * mesh_from_marker, mesh_from_marker =
   translation (0.006, -0.005, 0.0058) m, rotation 3 deg about (1, 2, 2)/3.

mocap4r2_msgs definitions (used verbatim, registered with get_types_from_msg):
taken from the rosidl-generated type-description sources of a built
mocap4r2_msgs (the raw .msg text embedded in rigid_body__description.c /
marker__description.c, MOCAP4ROS2-Project mocap4r2_msgs), which differ from
the constants first given to us (there: USE_INDEX=0, USE_NAME=1):
    Marker:      int8 USE_NAME=0 / int8 USE_INDEX=1 / int8 USE_BOTH=2 /
                 int8 id_type / int32 marker_index / string marker_name /
                 geometry_msgs/Point translation
    RigidBody:   string rigid_body_name / Marker[] markers /
                 geometry_msgs/Pose pose
    RigidBodies: std_msgs/Header header / uint32 frame_number /
                 mocap4r2_msgs/RigidBody[] rigidbodies
The RIHS01 hashes rosbags computes for Marker and RigidBody equal the ones in
that generated code (checked in main(): MOCAP4R2_RIHS01).

Deterministic: no random draws, no wall-clock times (stamps come from the
source; rosbags writes no times of its own).
"""
import argparse
import io
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
from mcap_ros2.reader import read_ros2_messages
from PIL import Image
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
MESH = "datasets/ycb_035_power_drill.stl"
# The offsets bag shows the large clamp: from the front at 1 m the drill
# leaves a turn (about (-0.67, 0.74, 0) of its frame) unfixed in every frame
# (pose-replay's "observability"), and that part of an offset out of reach;
# the clamp at 640x480 fixes all six motions in most frames.
MESH_B = "datasets/ycb_051_large_clamp.stl"
SIM_A = ["--trajectory", "front:1.0", "--duration", "2", "--seed", "3", "--fps", "15"]
SIM_B = ["--trajectory", "front:1.0", "--duration", "4", "--seed", "5", "--fps", "15",
         "--uav-oscillation", "0.04,0.8"]

ROSBAGS_VERSION = "0.11.9"
JPEG_QUALITY = 90
PNG_LEVEL = 9
AZURE_D = [0.45, -2.5, 0.0006, -0.0004, 1.4, 0.33, -2.3, 1.33]  # k1 k2 p1 p2 k3 k4 k5 k6
CLOCK_AHEAD_NS = 40_000_000
MESH_FROM_MARKER_T = [0.006, -0.005, 0.0058]
MESH_FROM_MARKER_AXIS = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0]
MESH_FROM_MARKER_DEG = 3.0
ODOM_EVERY = 12          # 120 Hz -> 10 Hz
TUM_LINK_HZ = 30

MARKER_MSG = """int8 USE_NAME=0
int8 USE_INDEX=1
int8 USE_BOTH=2

int8 id_type
int32 marker_index
string marker_name
geometry_msgs/Point translation"""
RIGID_BODY_MSG = """string rigid_body_name
Marker[] markers
geometry_msgs/Pose pose"""
RIGID_BODIES_MSG = """std_msgs/Header header
uint32 frame_number
mocap4r2_msgs/RigidBody[] rigidbodies"""
MOCAP4R2_RIHS01 = {
    "mocap4r2_msgs/msg/Marker":
        "RIHS01_0cadb14b00eb93dfd5d1b774f04f13efc0c2e08a3bee1abbaef9f67f6b10b943",
    "mocap4r2_msgs/msg/RigidBody":
        "RIHS01_7a1bca552c93a8da4f09083ef4327410b6687a95fe14db29292c4619166f5e66",
}

# --------------------------------------------------------------------------
# Rigid transforms as (q_xyzw, t), float64.
# --------------------------------------------------------------------------


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def qconj(q):
    return np.array([-q[0], -q[1], -q[2], q[3]])


def qrot(q, v):
    u = np.array(q[:3])
    w = q[3]
    v = np.asarray(v, dtype=float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qaxis(axis, angle):
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    s = np.sin(angle / 2.0)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, np.cos(angle / 2.0)])


def qrotvec(v):
    v = np.asarray(v, dtype=float)
    a = np.linalg.norm(v)
    return qaxis(v / a, a)


class Tf:
    """A rigid transform a_from_b: x_a = R(q) x_b + t."""

    def __init__(self, q, t):
        self.q = np.asarray(q, dtype=float)
        self.t = np.asarray(t, dtype=float)

    def __mul__(self, o):
        return Tf(qmul(self.q, o.q), self.t + qrot(self.q, o.t))

    def inv(self):
        qi = qconj(self.q)
        return Tf(qi, -qrot(qi, self.t))

    def matrix(self):
        x, y, z, w = self.q
        n = x * x + y * y + z * z + w * w
        s = 2.0 / n
        m = np.eye(4)
        m[:3, :3] = [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
        m[:3, 3] = self.t
        return m


IDENTITY = Tf([0, 0, 0, 1], [0, 0, 0])
OPTICAL_Q = np.array([-0.5, 0.5, -0.5, 0.5])  # x_fwd/y_left/z_up frame -> optical (z fwd, x right, y down)


def tf_from_pose(p):
    return Tf([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
              [p.position.x, p.position.y, p.position.z])


def tf_from_transform(t):
    return Tf([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w],
              [t.translation.x, t.translation.y, t.translation.z])


# --------------------------------------------------------------------------
# Source
# --------------------------------------------------------------------------


class Source:
    pass


def stamp_ns(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def load_source(path):
    s = Source()
    colour, depth, info = {}, {}, {}
    s.uav, s.obj = {}, {}
    s.body_from_camera = None
    for m in read_ros2_messages(str(path)):
        topic, msg = m.channel.topic, m.ros_msg
        if topic == "/camera/color/image_raw":
            assert msg.encoding == "rgb8" and msg.step == msg.width * 3, msg.encoding
            colour[stamp_ns(msg.header)] = np.frombuffer(bytes(msg.data), np.uint8).reshape(
                msg.height, msg.width, 3)
        elif topic == "/camera/depth/image_rect_raw":
            assert msg.encoding == "16UC1" and not msg.is_bigendian and msg.step == msg.width * 2
            depth[stamp_ns(msg.header)] = np.frombuffer(bytes(msg.data), "<u2").reshape(
                msg.height, msg.width)
        elif topic == "/camera/camera_info":
            info[stamp_ns(msg.header)] = msg
        elif topic in ("/mocap/uav/pose", "/mocap/object/pose"):
            assert msg.header.frame_id == "world"
            d = s.uav if topic == "/mocap/uav/pose" else s.obj
            d[stamp_ns(msg.header)] = tf_from_pose(msg.pose)
        elif topic == "/tf_static":
            for tr in msg.transforms:
                if tr.header.frame_id == "body" and tr.child_frame_id == "camera_color_optical_frame":
                    s.body_from_camera = tf_from_transform(tr.transform)
                    s.tf_static_ns = stamp_ns(tr.header)
    assert s.body_from_camera is not None
    s.stamps = sorted(colour)
    assert sorted(depth) == s.stamps and sorted(info) == s.stamps
    ci = info[s.stamps[0]]
    s.width, s.height = ci.width, ci.height
    k = list(ci.k)
    s.fx, s.cx, s.fy, s.cy = k[0], k[2], k[4], k[5]
    assert k[1] == 0 and k[3] == 0 and list(ci.d) == [0.0] * 5
    s.colour = [colour[t] for t in s.stamps]
    s.depth = [depth[t] for t in s.stamps]
    s.mocap_stamps = sorted(s.uav)
    assert sorted(s.obj) == s.mocap_stamps
    for t in s.stamps:
        assert t in s.uav, "camera stamp without a mocap sample"
    return s


def truth(s, stamp):
    """The source's camera_from_object at a camera stamp."""
    return (s.uav[stamp] * s.body_from_camera).inv() * s.obj[stamp]


# --------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------


def decimate_colour(rgb):
    a = rgb.astype(np.uint16)
    s = a[0::2, 0::2] + a[0::2, 1::2] + a[1::2, 0::2] + a[1::2, 1::2]
    return ((s + 2) // 4).astype(np.uint8)


def decimate_depth(d):
    return np.ascontiguousarray(d[0::2, 0::2])


def decimated_k(s):
    return (s.fx / 2.0, s.fy / 2.0, (s.cx + 0.5) / 2.0 - 0.5, (s.cy + 0.5) / 2.0 - 0.5,
            s.width // 2, s.height // 2)


def jpeg(rgb):
    bio = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(bio, format="JPEG", quality=JPEG_QUALITY)
    return bio.getvalue()


def compressed_depth_png(d):
    header = struct.pack("<iff", 0, 0.0, 0.0)
    bio = io.BytesIO()
    Image.fromarray(d.astype(np.uint16)).save(bio, format="PNG", compress_level=PNG_LEVEL)
    return header + bio.getvalue()


def decode_compressed_depth(data):
    fmt, a, b = struct.unpack_from("<iff", data, 0)
    assert (fmt, a, b) == (0, 0.0, 0.0)
    im = Image.open(io.BytesIO(bytes(data[12:])))
    return np.array(im).astype(np.uint16)


def rational_distort(x, y, D):
    k1, k2, p1, p2, k3, k4, k5, k6 = D
    r2 = x * x + y * y
    a = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    b = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    f = a / b
    xd = x * f + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * f + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def rational_undistort(xd, yd, D):
    """Newton iteration for the undistorted normalised point; residual < 1e-10."""
    k1, k2, p1, p2, k3, k4, k5, k6 = D
    x, y = xd.copy(), yd.copy()
    for _ in range(100):
        r2 = x * x + y * y
        a = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        b = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
        da = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        db = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        f = a / b
        df = (da * b - a * db) / (b * b)
        ex = x * f + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
        ey = y * f + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
        j11 = f + 2 * x * x * df + 2 * p1 * y + 6 * p2 * x
        j12 = 2 * x * y * df + 2 * p1 * x + 2 * p2 * y
        j21 = 2 * x * y * df + 2 * p1 * x + 2 * p2 * y
        j22 = f + 2 * y * y * df + 6 * p1 * y + 2 * p2 * x
        det = j11 * j22 - j12 * j21
        x = x - (j22 * ex - j12 * ey) / det
        y = y - (-j21 * ex + j11 * ey) / det
        rx, ry = rational_distort(x, y, D)
        res = max(np.max(np.abs(rx - xd)), np.max(np.abs(ry - yd)))
        if res < 1e-14:
            break
    assert res < 1e-10, res
    return x, y, res


class DistortionMap:
    """For each distorted output pixel, where it samples the pinhole source."""

    def __init__(self, fx, fy, cx, cy, w, h, D):
        v, u = np.mgrid[0:h, 0:w].astype(float)
        xd = (u - cx) / fx
        yd = (v - cy) / fy
        x, y, self.residual = rational_undistort(xd, yd, D)
        self.us = fx * x + cx
        self.vs = fy * y + cy
        self.w, self.h = w, h

    def colour(self, img):
        w, h = self.w, self.h
        inside = (self.us >= -0.5) & (self.us <= w - 0.5) & (self.vs >= -0.5) & (self.vs <= h - 0.5)
        us = np.clip(self.us, 0, w - 1)
        vs = np.clip(self.vs, 0, h - 1)
        x0 = np.minimum(np.floor(us).astype(int), w - 2)
        y0 = np.minimum(np.floor(vs).astype(int), h - 2)
        ax = (us - x0)[..., None]
        ay = (vs - y0)[..., None]
        f = img.astype(float)
        out = ((1 - ay) * ((1 - ax) * f[y0, x0] + ax * f[y0, x0 + 1])
               + ay * ((1 - ax) * f[y0 + 1, x0] + ax * f[y0 + 1, x0 + 1]))
        out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
        out[~inside] = 0
        return out

    def depth(self, d):
        w, h = self.w, self.h
        iu = np.floor(self.us + 0.5).astype(int)
        iv = np.floor(self.vs + 0.5).astype(int)
        ok = (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
        out = np.zeros((h, w), np.uint16)
        out[ok] = d[iv[ok], iu[ok]]
        return out


# --------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------

INF = QosTime(9223372036, 854775807)


def qos(durability, depth, reliability=QosReliability.RELIABLE):
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, INF, INF,
               QosLiveliness.AUTOMATIC, INF, False)


QOS_LATCHED = [qos(QosDurability.TRANSIENT_LOCAL, 1)]
QOS_SENSOR = [qos(QosDurability.VOLATILE, 10)]


class Msgs:
    """Message constructors for one typestore (ROS 1 or ROS 2 field names)."""

    def __init__(self, ts, ros1):
        self.ts = ts
        self.ros1 = ros1
        self.T = ts.types

    def time(self, ns):
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, ns, frame, seq=0):
        H = self.T["std_msgs/msg/Header"]
        if self.ros1:
            return H(seq=seq, stamp=self.time(ns), frame_id=frame)
        return H(stamp=self.time(ns), frame_id=frame)

    def vec3(self, v):
        return self.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def point(self, v):
        return self.T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, q):
        return self.T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(self, tf):
        return self.T["geometry_msgs/msg/Pose"](position=self.point(tf.t), orientation=self.quat(tf.q))

    def transform_stamped(self, ns, parent, child, tf, seq=0):
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent, seq), child_frame_id=child,
            transform=self.T["geometry_msgs/msg/Transform"](translation=self.vec3(tf.t), rotation=self.quat(tf.q)))

    def tf_message(self, transforms):
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def camera_info(self, ns, frame, k, model, D, seq=0):
        fx, fy, cx, cy, w, h = k
        K = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], float)
        R = np.eye(3).reshape(-1)
        P = np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], float)
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        CI = self.T["sensor_msgs/msg/CameraInfo"]
        common = dict(header=self.header(ns, frame, seq), height=h, width=w, distortion_model=model,
                      binning_x=0, binning_y=0, roi=roi)
        Dv = np.array(D, float)
        if self.ros1:
            return CI(D=Dv, K=K, R=R, P=P, **common)
        return CI(d=Dv, k=K, r=R, p=P, **common)

    def image(self, ns, frame, arr, encoding, seq=0):
        h, w = arr.shape[:2]
        data = np.frombuffer(np.ascontiguousarray(arr).tobytes(), np.uint8)
        step = len(data) // h
        return self.T["sensor_msgs/msg/Image"](header=self.header(ns, frame, seq), height=h, width=w,
                                               encoding=encoding, is_bigendian=0, step=step, data=data)

    def compressed(self, ns, frame, fmt, data):
        return self.T["sensor_msgs/msg/CompressedImage"](header=self.header(ns, frame), format=fmt,
                                                         data=np.frombuffer(data, np.uint8))

    def odometry(self, ns, frame, child, tf):
        T = self.T
        cov = np.zeros(36)
        zero = self.vec3([0, 0, 0])
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, frame), child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(tf), covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov.copy()))

    def pose_stamped(self, ns, frame, tf):
        return self.T["geometry_msgs/msg/PoseStamped"](header=self.header(ns, frame), pose=self.pose(tf))

    def rigid_bodies(self, ns, frame, number, bodies):
        T = self.T
        rbs = [T["mocap4r2_msgs/msg/RigidBody"](rigid_body_name=name, markers=[], pose=self.pose(tf))
               for name, tf in bodies]
        return T["mocap4r2_msgs/msg/RigidBodies"](header=self.header(ns, frame), frame_number=number,
                                                  rigidbodies=rbs)


def ros2_typestore():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(MARKER_MSG, "mocap4r2_msgs/msg/Marker"))
    types.update(get_types_from_msg(RIGID_BODY_MSG, "mocap4r2_msgs/msg/RigidBody"))
    types.update(get_types_from_msg(RIGID_BODIES_MSG, "mocap4r2_msgs/msg/RigidBodies"))
    ts.register(types)
    for name, h in MOCAP4R2_RIHS01.items():
        assert ts.hash_rihs01(name) == h, (name, ts.hash_rihs01(name))
    return ts


def ros1_typestore():
    ts = get_typestore(Stores.ROS1_NOETIC)
    # rosbags' Noetic store has no tf2_msgs; this is its one-line definition.
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    assert ts.generate_msgdef("tf2_msgs/msg/TFMessage")[1] == "94810edda583a504dfda3829e70d7eec"
    return ts


class Out2:
    """Collect (time, order, topic, msg) and write a rosbag2 MCAP folder in time order."""

    def __init__(self, path, ts):
        self.path, self.ts = path, ts
        self.topics = {}
        self.items = []

    def topic(self, name, msgtype, qos_profiles):
        self.topics[name] = (msgtype, qos_profiles)

    def add(self, ns, topic, msg, order=0):
        self.items.append((ns, order, len(self.items), topic, msg))

    def write(self):
        w = Writer2(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with w:
            conns = {name: w.add_connection(name, mt, typestore=self.ts, offered_qos_profiles=q)
                     for name, (mt, q) in self.topics.items()}
            for ns, _, _, topic, msg in sorted(self.items, key=lambda x: x[:3]):
                w.write(conns[topic], ns, self.ts.serialize_cdr(msg, self.topics[topic][0]))


# --------------------------------------------------------------------------
# The bags
# --------------------------------------------------------------------------

RS = "/camera/camera"
RS_COLOR = RS + "/color/image_raw/compressed"
RS_DEPTH = RS + "/aligned_depth_to_color/image_raw/compressedDepth"
RS_INFO = RS + "/color/camera_info"
RS_DEPTH_INFO = RS + "/aligned_depth_to_color/camera_info"
RS_OPTICAL = "camera_color_optical_frame"
# camera_link -> camera_color_frame: 15 mm to the side (+y, left) with a
# few-mrad factory rotation, as a D435's colour extrinsics look.
LINK_FROM_COLOR = Tf(qrotvec([0.0021, -0.0013, 0.0009]), [0.0, 0.015, 0.0])
COLOR_FROM_OPTICAL = Tf(OPTICAL_Q, [0, 0, 0])
LINK_FROM_DEPTH = IDENTITY
DEPTH_FROM_DEPTH_OPTICAL = Tf(OPTICAL_Q, [0, 0, 0])


def realsense_static(s, m, ns):
    """base_link -> camera_link chosen so that the chain gives body_from_camera."""
    base_from_link = s.body_from_camera * (LINK_FROM_COLOR * COLOR_FROM_OPTICAL).inv()
    robot = m.tf_message([m.transform_stamped(ns, "base_link", "camera_link", base_from_link)])
    camera = m.tf_message([
        m.transform_stamped(ns, "camera_link", "camera_depth_frame", LINK_FROM_DEPTH),
        m.transform_stamped(ns, "camera_depth_frame", "camera_depth_optical_frame", DEPTH_FROM_DEPTH_OPTICAL),
        m.transform_stamped(ns, "camera_link", "camera_color_frame", LINK_FROM_COLOR),
        m.transform_stamped(ns, "camera_color_frame", RS_OPTICAL, COLOR_FROM_OPTICAL),
    ])
    return robot, camera


def same(x):
    return x


def realsense_images(s, m, out, full=False):
    """The realsense-ros images; at 320x240, or at the source's 640x480
    with `full` (the offsets bag)."""
    k = (s.fx, s.fy, s.cx, s.cy, s.width, s.height) if full else decimated_k(s)
    dc, dd = (same, same) if full else (decimate_colour, decimate_depth)
    out.topic(RS_COLOR, "sensor_msgs/msg/CompressedImage", QOS_SENSOR)
    out.topic(RS_DEPTH, "sensor_msgs/msg/CompressedImage", QOS_SENSOR)
    out.topic(RS_INFO, "sensor_msgs/msg/CameraInfo", QOS_SENSOR)
    out.topic(RS_DEPTH_INFO, "sensor_msgs/msg/CameraInfo", QOS_SENSOR)
    out.topic("/tf_static", "tf2_msgs/msg/TFMessage", QOS_LATCHED)
    robot, camera = realsense_static(s, m, s.tf_static_ns)
    out.add(s.tf_static_ns, "/tf_static", robot, order=-2)
    out.add(s.tf_static_ns, "/tf_static", camera, order=-1)
    for t, rgb, d in zip(s.stamps, s.colour, s.depth):
        out.add(t, RS_COLOR, m.compressed(t, RS_OPTICAL, "rgb8; jpeg compressed bgr8", jpeg(dc(rgb))), 1)
        out.add(t, RS_INFO, m.camera_info(t, RS_OPTICAL, k, "plumb_bob", [0.0] * 5), 2)
        out.add(t, RS_DEPTH, m.compressed(t, RS_OPTICAL, "16UC1; compressedDepth png",
                                          compressed_depth_png(dd(d))), 3)
        out.add(t, RS_DEPTH_INFO, m.camera_info(t, RS_OPTICAL, k, "plumb_bob", [0.0] * 5), 4)


def write_realsense(s, path, ts):
    m = Msgs(ts, ros1=False)
    out = Out2(path, ts)
    realsense_images(s, m, out)
    out.topic("/mocap/uav/odom", "nav_msgs/msg/Odometry", QOS_SENSOR)
    out.topic("/mocap/drill/odom", "nav_msgs/msg/Odometry", QOS_SENSOR)
    for t in s.mocap_stamps[::ODOM_EVERY]:
        out.add(t, "/mocap/uav/odom", m.odometry(t, "world", "base_link", s.uav[t]), 0)
        out.add(t, "/mocap/drill/odom", m.odometry(t, "world", "drill", s.obj[t]), 0)
    out.write()


# camera_base (x forward, y left, z up) -> rgb_camera_link (optical): the
# colour camera 32 mm to the right of the housing centre and 1 mm up, with a
# small calibration rotation (a few mrad) on top of the axis swap.
BASE_FROM_RGB = Tf(qmul(qrotvec([-0.0052, 0.0014, 0.0031]), OPTICAL_Q), [-0.00124, -0.03203, 0.00105])


def write_azure(s, path, ts):
    m = Msgs(ts, ros1=False)
    out = Out2(path, ts)
    k = decimated_k(s)
    fx, fy, cx, cy, w, h = k
    dmap = DistortionMap(fx, fy, cx, cy, w, h, AZURE_D)
    out.topic("/rgb/image_raw", "sensor_msgs/msg/Image", QOS_SENSOR)
    out.topic("/rgb/camera_info", "sensor_msgs/msg/CameraInfo", QOS_SENSOR)
    out.topic("/depth_to_rgb/image_raw", "sensor_msgs/msg/Image", QOS_SENSOR)
    out.topic("/depth_to_rgb/camera_info", "sensor_msgs/msg/CameraInfo", QOS_SENSOR)
    out.topic("/tf_static", "tf2_msgs/msg/TFMessage", QOS_LATCHED)
    out.topic("/rigid_bodies", "mocap4r2_msgs/msg/RigidBodies", [qos(QosDurability.VOLATILE, 1000)])
    t0 = s.tf_static_ns
    out.add(t0, "/tf_static", m.tf_message([m.transform_stamped(t0, "camera_base", "rgb_camera_link", BASE_FROM_RGB)]), -1)
    frame = "rgb_camera_link"
    for t, rgb, d in zip(s.stamps, s.colour, s.depth):
        c = dmap.colour(decimate_colour(rgb))
        bgra = np.concatenate([c[..., ::-1], np.full(c.shape[:2] + (1,), 255, np.uint8)], axis=2)
        out.add(t, "/rgb/image_raw", m.image(t, frame, bgra, "bgra8"), 1)
        out.add(t, "/rgb/camera_info", m.camera_info(t, frame, k, "rational_polynomial", AZURE_D), 2)
        dd = dmap.depth(decimate_depth(d))
        out.add(t, "/depth_to_rgb/image_raw", m.image(t, frame, dd.astype("<u2"), "16UC1"), 3)
        out.add(t, "/depth_to_rgb/camera_info", m.camera_info(t, frame, k, "rational_polynomial", AZURE_D), 4)
    rgb_from_base = BASE_FROM_RGB.inv()
    for i, t in enumerate(s.mocap_stamps):
        world_from_base = s.uav[t] * s.body_from_camera * rgb_from_base
        out.add(t, "/rigid_bodies", m.rigid_bodies(t, "map", 48_000 + i,
                                                   [("uav", world_from_base), ("drill", s.obj[t])]), 0)
    out.write()
    return dmap.residual


def write_tum(s, path, ts):
    m = Msgs(ts, ros1=True)
    k = decimated_k(s)
    frame = "/openni_rgb_optical_frame"
    items = []
    seq = {}

    def nxt(topic):
        seq[topic] = seq.get(topic, -1) + 1
        return seq[topic]

    for t, rgb, d in zip(s.stamps, s.colour, s.depth):
        c = decimate_colour(rgb)
        dm = decimate_depth(d).astype(np.float32) / np.float32(1000.0)
        dm[decimate_depth(d) == 0] = np.nan
        items.append((t, 1, "rgb", "/camera/rgb/image_color", "sensor_msgs/msg/Image",
                      m.image(t, frame, c, "rgb8", nxt("rgb"))))
        items.append((t, 2, "info", "/camera/rgb/camera_info", "sensor_msgs/msg/CameraInfo",
                      m.camera_info(t, frame, k, "plumb_bob", [0.0] * 5, nxt("info"))))
        items.append((t, 3, "depth", "/camera/depth/image", "sensor_msgs/msg/Image",
                      m.image(t, frame, dm.astype("<f4"), "32FC1", nxt("depth"))))
    for t in s.mocap_stamps:
        items.append((t, 0, "mocap", "/tf", "tf2_msgs/msg/TFMessage", m.tf_message([
            m.transform_stamped(t, "/world", "/kinect", s.uav[t]),
            m.transform_stamped(t, "/world", "/drill", s.obj[t])])))
    t_first, t_last = s.mocap_stamps[0], s.mocap_stamps[-1]
    n = 0
    while True:
        t = t_first + round(n * 1e9 / TUM_LINK_HZ)
        if t > t_last:
            break
        items.append((t, 0, "link", "/tf", "tf2_msgs/msg/TFMessage", m.tf_message([
            m.transform_stamped(t, "/kinect", frame, s.body_from_camera)])))
        n += 1
    callerid = {"rgb": "/openni_camera", "info": "/openni_camera", "depth": "/openni_camera",
                "mocap": "/mocap", "link": "/kinect_link_broadcaster"}
    w = Writer1(path)
    w.set_compression(Writer1.CompressionFormat.LZ4)
    with w:
        conns = {}
        for key, topic, mt in [("rgb", "/camera/rgb/image_color", "sensor_msgs/msg/Image"),
                               ("depth", "/camera/depth/image", "sensor_msgs/msg/Image"),
                               ("info", "/camera/rgb/camera_info", "sensor_msgs/msg/CameraInfo"),
                               ("mocap", "/tf", "tf2_msgs/msg/TFMessage"),
                               ("link", "/tf", "tf2_msgs/msg/TFMessage")]:
            conns[key] = w.add_connection(topic, mt, typestore=ts, callerid=callerid[key], latching=0)
        order = sorted(range(len(items)), key=lambda i: (items[i][0], items[i][1], i))
        for i in order:
            t, _, key, _, mt, msg = items[i]
            w.write(conns[key], t, ts.serialize_ros1(msg, mt))


def mesh_from_marker():
    return Tf(qaxis(MESH_FROM_MARKER_AXIS, np.radians(MESH_FROM_MARKER_DEG)), MESH_FROM_MARKER_T)


def write_offsets(s, path, ts):
    m = Msgs(ts, ros1=False)
    out = Out2(path, ts)
    # 640x480: at 320x240 the clamp's weakest turn is fixed in too few
    # frames for that part of the marker offset to be recovered.
    realsense_images(s, m, out, full=True)
    out.topic("/mocap/uav/pose", "geometry_msgs/msg/PoseStamped", QOS_SENSOR)
    out.topic("/mocap/clamp/pose", "geometry_msgs/msg/PoseStamped", QOS_SENSOR)
    mfm = mesh_from_marker()
    for t in s.mocap_stamps:
        ta = t + CLOCK_AHEAD_NS
        out.add(ta, "/mocap/uav/pose", m.pose_stamped(ta, "world", s.uav[t]), 0)
        out.add(ta, "/mocap/clamp/pose", m.pose_stamped(ta, "world", s.obj[t] * mfm), 0)
    out.write()
    info = {
        "mocap_clock_ahead_s": CLOCK_AHEAD_NS / 1e9,
        "mesh_from_marker": {"t": [float(x) for x in mfm.t], "q_xyzw": [float(x) for x in mfm.q]},
        "convention": (
            "Every mocap header stamp and message time is true_time + mocap_clock_ahead_s, so the pose "
            "stamped T was measured at T - 0.040 s (camera stamps are true); the /mocap/clamp/pose pose "
            "is world_from_marker = world_from_mesh * mesh_from_marker (x_mesh = R(q) x_marker + t, "
            "quaternion x, y, z, w), so world_from_mesh = world_from_marker * mesh_from_marker^-1; "
            "/mocap/uav/pose is world_from_base_link (= body) with the same clock error."),
        "rotation_axis": MESH_FROM_MARKER_AXIS,
        "rotation_deg": MESH_FROM_MARKER_DEG,
    }
    (path / "offsets.json").write_text(json.dumps(info, indent=2) + "\n")


# --------------------------------------------------------------------------
# Read-back checks (rosbags AnyReader)
# --------------------------------------------------------------------------


def read_all(path):
    paths = [Path(path)]
    out = {}
    with AnyReader(paths) as r:
        print(f"{Path(path).name}:")
        for c in sorted(r.connections, key=lambda c: (c.topic, c.id)):
            extra = ""
            if hasattr(c.ext, "callerid") and c.ext.callerid:
                extra = f"  callerid {c.ext.callerid}"
            print(f"  {c.topic:58s} {c.msgcount:4d}  {c.msgtype}{extra}")
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    return out


def static_tree(msgs):
    tree = {}
    for _, m in msgs:
        for tr in m.transforms:
            tree[tr.child_frame_id] = (tr.header.frame_id, tf_from_transform(tr.transform))
    return tree


def chain(tree, root, frame):
    acc = IDENTITY
    while frame != root:
        parent, tf = tree[frame]
        acc = tf * acc
        frame = parent
    return acc


def check(name, s, got_by_stamp, worst):
    n = 0
    for t, got in got_by_stamp:
        err = np.max(np.abs(got.matrix() - truth(s, t).matrix()))
        worst[name] = max(worst.get(name, 0.0), err)
        assert err < 1e-9, (name, t, err)
        n += 1
    assert n > 0
    print(f"  truth: {n} camera stamps, max |camera_from_object - source| = {worst[name]:.2e}")


def stamp_of(msg):
    return stamp_ns(msg.header)


def check_realsense(s, path, worst, mocap, full=False):
    b = read_all(path)
    dc, dd = (same, same) if full else (decimate_colour, decimate_depth)
    w, h = (s.width, s.height) if full else (s.width // 2, s.height // 2)
    tree = static_tree(b["/tf_static"])
    col = b[RS_COLOR]
    assert all(m.header.frame_id == RS_OPTICAL and m.format == "rgb8; jpeg compressed bgr8" for _, m in col)
    # images: depth exact, colour close to the decimated source
    for i in (0, len(s.stamps) - 1):
        t = s.stamps[i]
        _, dm = [x for x in b[RS_DEPTH] if stamp_of(x[1]) == t][0]
        assert dm.format == "16UC1; compressedDepth png"
        assert np.array_equal(decode_compressed_depth(dm.data), dd(s.depth[i]))
        _, cm = [x for x in col if stamp_of(x[1]) == t][0]
        dec = np.array(Image.open(io.BytesIO(bytes(cm.data))).convert("RGB")).astype(float)
        ref = dc(s.colour[i]).astype(float)
        psnr = 10 * np.log10(255.0 ** 2 / np.mean((dec - ref) ** 2))
        assert dec.shape == (h, w, 3) and psnr > 30, psnr
    _, ci = b[RS_INFO][0]
    assert (ci.width, ci.height) == (w, h)
    base_from_cam = chain(tree, "base_link", RS_OPTICAL)
    uav = {stamp_of(m): m for _, m in b[mocap[0]]}
    drill = {stamp_of(m): m for _, m in b[mocap[1]]}
    got = []
    for _, im in col:
        t = stamp_of(im)
        tm = t + mocap[2]
        if tm not in uav:
            continue
        pu, pd = uav[tm], drill[tm]
        wfb = tf_from_pose(pu.pose.pose if hasattr(pu.pose, "pose") else pu.pose)
        wfo = tf_from_pose(pd.pose.pose if hasattr(pd.pose, "pose") else pd.pose)
        if mocap[3] is not None:
            wfo = wfo * mocap[3].inv()
        got.append((t, (wfb * base_from_cam).inv() * wfo))
    check(path.name, s, got, worst)


def check_azure(s, path, worst):
    b = read_all(path)
    tree = static_tree(b["/tf_static"])
    base_from_rgb = chain(tree, "camera_base", "rgb_camera_link")
    _, ci = b["/rgb/camera_info"][0]
    assert ci.distortion_model == "rational_polynomial" and list(ci.d) == AZURE_D
    _, im = b["/rgb/image_raw"][0]
    assert im.encoding == "bgra8" and im.step == im.width * 4
    _, dm = b["/depth_to_rgb/image_raw"][0]
    assert dm.encoding == "16UC1" and dm.header.frame_id == "rgb_camera_link"
    rb = {}
    for _, m in b["/rigid_bodies"]:
        assert m.header.frame_id == "map"
        rb[stamp_of(m)] = {r.rigid_body_name: tf_from_pose(r.pose) for r in m.rigidbodies}
    got = []
    for _, im in b["/rgb/image_raw"]:
        t = stamp_of(im)
        wfb, wfo = rb[t]["uav"], rb[t]["drill"]
        got.append((t, (wfb * base_from_rgb).inv() * wfo))
    check(path.name, s, got, worst)


def check_tum(s, path, worst):
    b = read_all(path)
    mocap, link = {}, None
    for _, m in b["/tf"]:
        for tr in m.transforms:
            if tr.header.frame_id == "/world":
                mocap.setdefault(stamp_ns(tr.header), {})[tr.child_frame_id] = tf_from_transform(tr.transform)
            else:
                assert (tr.header.frame_id, tr.child_frame_id) == ("/kinect", "/openni_rgb_optical_frame")
                link = tf_from_transform(tr.transform)
    for topic in ("/camera/rgb/image_color", "/camera/depth/image", "/camera/rgb/camera_info"):
        for i, (t, m) in enumerate(b[topic]):
            assert m.header.frame_id == "/openni_rgb_optical_frame" and m.header.seq == i
            assert t == stamp_of(m)
    _, dm = b["/camera/depth/image"][0]
    d = np.frombuffer(bytes(dm.data), "<f4").reshape(dm.height, dm.width)
    ref = decimate_depth(s.depth[0])
    assert dm.encoding == "32FC1" and np.array_equal(np.isnan(d), ref == 0)
    assert np.allclose(d[ref > 0], ref[ref > 0] / 1000.0, rtol=0, atol=1e-7)
    got = []
    for _, im in b["/camera/rgb/image_color"]:
        t = stamp_of(im)
        got.append((t, (mocap[t]["/kinect"] * link).inv() * mocap[t]["/drill"]))
    check(path.name, s, got, worst)


def dir_size(p):
    p = Path(p)
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


README = """# Foreign ROS recordings (made with rosbags {version})

Bags written by the Python package [rosbags](https://gitlab.com/ternaris/rosbags)
{version} (not by our writer), laid out as other software writes them, for the
tests that read recordings of other tools. Made by
`tests/ref/make_foreign_bags.py` (deterministic: no random draws, no
wall-clock times) from two recordings of our own simulator:

    aerograsp sim-record --mesh {mesh} {sim_a} --out /tmp/src_a.mcap
    aerograsp sim-record --mesh {mesh_b} {sim_b} --out /tmp/src_b.mcap
    python3 -m venv /tmp/rosbags-venv
    /tmp/rosbags-venv/bin/pip install rosbags=={version} numpy mcap==1.6.0 mcap-ros2-support==0.6.0 pillow
    /tmp/rosbags-venv/bin/python tests/ref/make_foreign_bags.py

The script reads the source with `mcap`/`mcap_ros2`, writes with rosbags and
reads every output back with rosbags' AnyReader, checking that the TF chain
of each bag gives the source's camera_from_object at every camera stamp with
a mocap sample to < 1e-9 (source truth: camera_from_object =
(world_from_body * body_from_camera)^-1 * world_from_object).

All images but offsets/ are decimated from 640x480 to 320x240 (colour: 2x2 box average;
depth: top-left sample of each 2x2 block; fx/2, fy/2,
cx' = (cx + 0.5)/2 - 0.5, cy' likewise). Message (log) time = header stamp.
rosbag2 folders: metadata.yaml version 9 (`ros_distro: rosbags`) and one
MCAP file named `<folder>.mcap` (rosbags' naming, not rosbag2's
`<folder>_0.mcap`), zstd chunk compression (rosbags CompressionMode.STORAGE),
chunks of about 1 MiB, no chunk CRCs.

| bag | source | size |
|---|---|---|
{sizes}
| **total** | | **{total}** |

## realsense_ros2/ — realsense-ros 4.x layout

- `/camera/camera/color/image_raw/compressed` sensor_msgs/msg/CompressedImage,
  JPEG quality 90, format `rgb8; jpeg compressed bgr8`, frame_id
  `camera_color_optical_frame`, 15 Hz.
- `/camera/camera/aligned_depth_to_color/image_raw/compressedDepth`
  sensor_msgs/msg/CompressedImage, format `16UC1; compressedDepth png`: a
  12-byte ConfigHeader (int32 format = 0, float32 depthQuantA = 0, float32
  depthQuantB = 0, little endian) then a 16-bit greyscale PNG in millimetres.
- `/camera/camera/color/camera_info`, `/camera/camera/aligned_depth_to_color/camera_info`
  sensor_msgs/msg/CameraInfo, plumb_bob, D = 5 zeros.
- `/tf_static` tf2_msgs/msg/TFMessage, QoS transient local, 2 messages:
  `base_link -> camera_link` (robot), and `camera_link -> camera_depth_frame
  -> camera_depth_optical_frame`, `camera_link -> camera_color_frame ->
  camera_color_optical_frame` (camera node; colour frame 15 mm to +y of
  camera_link with a few-mrad rotation; colour/depth frame -> optical =
  quaternion (-0.5, 0.5, -0.5, 0.5)). base_link is the source's `body`.
- `/mocap/uav/odom`, `/mocap/drill/odom` nav_msgs/msg/Odometry, 10 Hz (every
  12th 120 Hz sample), frame_id `world`, child_frame_id `base_link` / `drill`
  (the mesh frame), zero twist and covariances. Only every 3rd camera frame
  has an odometry sample at its stamp.

## azure_kinect/ — Azure Kinect ROS driver layout

- `/rgb/image_raw` sensor_msgs/msg/Image bgra8 (alpha 255),
  `/depth_to_rgb/image_raw` 16UC1 millimetres (0 = no depth), frame_id
  `rgb_camera_link` (optical axes: z forward, x right, y down).
- `/rgb/camera_info`, `/depth_to_rgb/camera_info`: distortion_model
  `rational_polynomial`, D = [k1, k2, p1, p2, k3, k4, k5, k6] =
  {azure_d}, K = P[:3,:3] = the decimated pinhole K.
  The images are really distorted with OpenCV's rational model: each output
  pixel's undistorted normalised point is found by Newton's method (residual
  {residual:.1e}), projected with the same K into the pinhole image, colour
  sampled bilinearly, depth nearest-neighbour (values unchanged: the z of the
  sampled pinhole pixel).
- `/tf_static`: `camera_base -> rgb_camera_link` (colour camera 32 mm to the
  right of the housing, a few-mrad rotation on top of the optical axis swap).
- `/rigid_bodies` mocap4r2_msgs/msg/RigidBodies, 120 Hz, frame_id `map`
  (= world), frame_number counting from 48000, two bodies per message: `uav`
  = the pose of camera_base (world_from_body * body_from_camera *
  rgb_camera_link_from_camera_base, so the chain keeps the truth) and `drill`
  = the mesh frame; markers empty. Definitions (from the rosidl-generated
  sources of mocap4r2_msgs; RIHS01 of Marker and RigidBody checked):
  Marker `int8 USE_NAME=0, int8 USE_INDEX=1, int8 USE_BOTH=2, int8 id_type,
  int32 marker_index, string marker_name, geometry_msgs/Point translation`;
  RigidBody `string rigid_body_name, Marker[] markers, geometry_msgs/Pose
  pose`; RigidBodies `std_msgs/Header header, uint32 frame_number,
  mocap4r2_msgs/RigidBody[] rigidbodies`.

## tum_ros1.bag — TUM RGB-D benchmark layout, ROS 1

ROS bag 2.0, chunks lz4-compressed (rosbags' lz4 frame compressor), message
time = header stamp, header.seq counting per topic from 0.

- `/camera/rgb/image_color` sensor_msgs/Image rgb8, `/camera/depth/image`
  sensor_msgs/Image 32FC1 metres (NaN = no depth), `/camera/rgb/camera_info`
  (plumb_bob, zeros), frame_id `/openni_rgb_optical_frame`.
- `/tf` tf2_msgs/TFMessage on two connections: callerid `/mocap`, 120 Hz,
  one message per sample with `/world -> /kinect` (the UAV body) and `/world
  -> /drill`; callerid `/kinect_link_broadcaster`, 30 Hz, `/kinect ->
  /openni_rgb_optical_frame` (= the source's body_from_camera). No `/tf_static`.

## offsets/ — two known mocap errors

As realsense_ros2 (compressed images, realsense names, same TF), from src_b
(the large clamp, 60 frames, UAV oscillation 4 cm at 0.8 Hz, at the
source's 640x480: at 320x240 the clamp's weakest turn is fixed in too few
frames for that part of the offset to be recovered), but mocap as
geometry_msgs/msg/PoseStamped at 120 Hz on `/mocap/uav/pose` (world_from
base_link) and `/mocap/clamp/pose`, frame_id `world`, with:

- the mocap clock {ahead} s ahead: every mocap header stamp and message time
  is true time + {ahead} s;
- the clamp's rigid body offset from the mesh frame: published pose =
  world_from_marker = world_from_mesh * mesh_from_marker, mesh_from_marker =
  translation {t} m, rotation {deg} deg about (1, 2, 2)/3, quaternion (x, y, z, w)
  {q}.

`offsets/offsets.json` holds these values and the convention.

## Attribution

The objects are the YCB power drill (035) and large clamp (051) meshes,
from "The YCB Object and Model Set" (Calli et al.), CC BY 4.0; see
datasets/README.md. These bags are derived renderings of them.
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src-a", default="/tmp/src_a.mcap")
    ap.add_argument("--src-b", default="/tmp/src_b.mcap")
    ap.add_argument("--out", default=str(HERE / "foreign"))
    ap.add_argument("--aerograsp", default=os.environ.get("AEROGRASP", str(REPO / "target/release/aerograsp")))
    args = ap.parse_args()

    from importlib.metadata import version
    assert version("rosbags") == ROSBAGS_VERSION, version("rosbags")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for src, sim, mesh in ((args.src_a, SIM_A, MESH), (args.src_b, SIM_B, MESH_B)):
        if not Path(src).exists():
            cmd = [args.aerograsp, "sim-record", "--mesh", str(REPO / mesh), *sim, "--out", src]
            print("+", " ".join(cmd))
            subprocess.run(cmd, check=True)

    names = ["realsense_ros2", "azure_kinect", "tum_ros1.bag", "offsets"]
    for n in names:
        p = out / n
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()

    a = load_source(args.src_a)
    b = load_source(args.src_b)
    ts2 = ros2_typestore()
    ts1 = ros1_typestore()

    write_realsense(a, out / "realsense_ros2", ts2)
    residual = write_azure(a, out / "azure_kinect", ts2)
    write_tum(a, out / "tum_ros1.bag", ts1)
    write_offsets(b, out / "offsets", ts2)

    worst = {}
    check_realsense(a, out / "realsense_ros2", worst, ("/mocap/uav/odom", "/mocap/drill/odom", 0, None))
    check_azure(a, out / "azure_kinect", worst)
    check_tum(a, out / "tum_ros1.bag", worst)
    check_realsense(b, out / "offsets", worst,
                    ("/mocap/uav/pose", "/mocap/clamp/pose", CLOCK_AHEAD_NS, mesh_from_marker()), full=True)

    sizes = {n: dir_size(out / n) for n in names}
    srcs = {"realsense_ros2": "src_a", "azure_kinect": "src_a", "tum_ros1.bag": "src_a", "offsets": "src_b"}
    total_bags = sum(sizes.values())
    mfm = mesh_from_marker()
    readme = README.format(
        version=ROSBAGS_VERSION, mesh=MESH, mesh_b=MESH_B, sim_a=" ".join(SIM_A), sim_b=" ".join(SIM_B),
        sizes="\n".join(f"| `{n}{'/' if not n.endswith('.bag') else ''}` | {srcs[n]} | {sizes[n] / 1e6:.2f} MB |"
                        for n in names),
        total=f"{total_bags / 1e6:.2f} MB", azure_d=AZURE_D, residual=max(residual, 1e-16),
        ahead=CLOCK_AHEAD_NS / 1e9, t=MESH_FROM_MARKER_T, deg=MESH_FROM_MARKER_DEG,
        q="(" + ", ".join(f"{x:.12f}" for x in mfm.q) + ")")
    (out / "README.md").write_text(readme)
    for f in sorted(p for p in out.rglob("*") if p.is_file()):
        print(f"{f.stat().st_size:10d}  {f.relative_to(out)}")
    print(f"total {dir_size(out) / 1e6:.2f} MB in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
