#!/usr/bin/env python3
"""Reads a rosbag2 bag folder with rosbags' rosbag2 reader (which goes by metadata.yaml, as
`ros2 bag info/play` do): prints its topics with types, message counts and offered QoS
durability, the message count and the time span as JSON; every message is deserialised.
Exits non-zero when rosbags refuses the folder."""
import json
import pathlib
import sys

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

folder = pathlib.Path(sys.argv[1])
store = get_typestore(Stores.ROS2_JAZZY)
with Reader(folder) as reader:
    topics = {}
    for c in reader.connections:
        qos = c.ext.offered_qos_profiles
        topics[c.topic] = {
            "type": c.msgtype,
            "count": c.msgcount,
            "durability": [q.durability.name.lower() for q in qos],
        }
    decoded = 0
    for connection, _, raw in reader.messages():
        if connection.msgtype in store.types:
            store.deserialize_cdr(raw, connection.msgtype)
            decoded += 1
    print(json.dumps({"topics": topics, "message_count": reader.message_count, "duration_ns": reader.duration,
                      "decoded": decoded}))
