#!/usr/bin/env python3
"""Checks a bag with two independent readers: `mcap` (PyPI) and `rosbags` (PyPI).

Usage: check_bag.py BAG [--count TOPIC=N ...] [--depth-png-dir DIR] [--json]

- mcap: profile `ros2`, every schema `ros2msg`, every channel `cdr`, the message counts.
- rosbags: builds its types from the bag's own schema texts (so the definitions must be
  complete) and decodes every message.
- with --depth-png-dir, each /depth_to_rgb/image_raw frame must equal the folder's PNG, pixel
  for pixel (in order).
Prints a JSON summary; exits non-zero on the first failure.
"""
import argparse
import json
import pathlib
import sys

import numpy as np
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg


def fail(msg):
    print(f"check_bag: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def split_definitions(name, text):
    """Splits a ros2msg schema (main type + `MSG: pkg/Type` sections) into rosbags types."""
    types = {}
    parts = text.split("\n" + "=" * 80 + "\n")
    types.update(get_types_from_msg(parts[0], name))
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        if not header.startswith("MSG: "):
            fail(f"{name}: bad section header {header!r}")
        sub = header[5:].strip()
        pkg, _, typ = sub.partition("/")
        types.update(get_types_from_msg(body, f"{pkg}/msg/{typ}"))
    return types


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bag")
    ap.add_argument("--count", action="append", default=[])
    ap.add_argument("--depth-png-dir")
    args = ap.parse_args()

    ts = get_typestore(Stores.EMPTY)
    counts = {}
    decoded = 0
    depth_frames = []
    with open(args.bag, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        if header.profile != "ros2":
            fail(f"profile {header.profile!r}, expected 'ros2'")
        registered = set()
        for schema, channel, message in reader.iter_messages():
            if schema.encoding != "ros2msg":
                fail(f"{channel.topic}: schema encoding {schema.encoding!r}")
            if channel.message_encoding != "cdr":
                fail(f"{channel.topic}: message encoding {channel.message_encoding!r}")
            if schema.name not in registered:
                ts.register(split_definitions(schema.name, schema.data.decode()))
                registered.add(schema.name)
            msg = ts.deserialize_cdr(message.data, schema.name)
            decoded += 1
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if args.depth_png_dir and channel.topic == "/depth_to_rgb/image_raw":
                if msg.encoding != "16UC1":
                    fail(f"depth encoding {msg.encoding}")
                depth_frames.append(np.frombuffer(bytes(msg.data), dtype="<u2").reshape(msg.height, msg.width))

    for spec in args.count:
        topic, _, n = spec.partition("=")
        if counts.get(topic, 0) != int(n):
            fail(f"{topic}: {counts.get(topic, 0)} messages, expected {n}")

    compared = 0
    if args.depth_png_dir:
        from PIL import Image
        pngs = sorted(pathlib.Path(args.depth_png_dir).glob("*.png"))
        if len(pngs) != len(depth_frames):
            fail(f"{len(depth_frames)} depth frames for {len(pngs)} PNGs")
        for png, frame in zip(pngs, depth_frames):
            ref = np.asarray(Image.open(png)).astype(np.uint16)
            if ref.shape != frame.shape or not np.array_equal(ref, frame):
                fail(f"{png.name}: depth pixels differ from the PNG")
            compared += 1

    print(json.dumps({"decoded": decoded, "counts": counts, "depth_frames_compared": compared}))


if __name__ == "__main__":
    main()
