#!/usr/bin/env python3
"""Independent DDS peer: a client of the llm_bridge node's language commands on Cyclone DDS (PyPI
`cyclonedds`), what `ros2 topic pub --once /o3dsim/command std_msgs/msg/String "{data: ...}"` and
`ros2 topic echo /o3dsim/command_status` do together.

Types from ros_idl.py: std_msgs/String and o3dsim_msgs/CommandStatus (written from
msgs/ros/o3dsim_msgs/msg/CommandStatus.msg), geometry_msgs/PoseStamped; nothing from o3dsim's
Rust types. Writes each COMMAND on `rt/o3dsim/command` (reliable, volatile, keep last 10), the
next one only once the previous has reached a final state (SUCCEEDED, FAILED,
NEEDS_CLARIFICATION, CANCELED, REJECTED) on `rt/o3dsim/command_status` (reliable reader), so no
command cancels another. With `--goal-topic T` it also reads PoseStamped goals on T (`/goal_pose`).

Prints `MATCHED` once the command writer has a matched reader and every reader a matched writer,
then one JSON line per message received, as topic_subscriber.py does:
  {"topic": "/o3dsim/command_status", "type": "o3dsim_msgs/msg/CommandStatus", "msg": {...}}
  {"topic": "/goal_pose", "type": "geometry_msgs/msg/PoseStamped", "msg": {...}}
Exits 0 once every command reached a final state (after `--linger-s` more reading, for goals still
in flight), 1 on timeout.

Run inside `shared/tools/netns-lo` only. Usage:
  command_client.py [--domain N] [--timeout-s 30] [--goal-topic /goal_pose] COMMAND...
"""
import argparse
import json
import sys
import time

import ros_idl

ros_idl.loopback_only("command_client.py")
from ros_idl import (CommandStatus, DataReader, DataWriter, DomainParticipant, PoseStamped, String,  # noqa: E402
                     Topic, reliable_qos, to_json)

# CommandStatus.msg: SUCCEEDED=3 FAILED=4 NEEDS_CLARIFICATION=5 CANCELED=6 REJECTED=7.
FINAL_STATES = {3, 4, 5, 6, 7}


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--timeout-s", type=float, default=30.0)
    ap.add_argument("--goal-topic", help="also read geometry_msgs/PoseStamped goals on this topic")
    ap.add_argument("--linger-s", type=float, default=0.5, help="read on this long after the last final state")
    ap.add_argument("commands", nargs="+")
    a = ap.parse_args()

    dp = DomainParticipant(a.domain)
    writer = DataWriter(dp, Topic(dp, "rt/o3dsim/command", String), qos=reliable_qos())
    readers = [("/o3dsim/command_status", "o3dsim_msgs/msg/CommandStatus", CommandStatus)]
    if a.goal_topic:
        readers.append((a.goal_topic, "geometry_msgs/msg/PoseStamped", PoseStamped))
    readers = [(t, ty, cls, DataReader(dp, Topic(dp, "rt" + t, cls), qos=reliable_qos(depth=100)))
               for t, ty, cls in readers]
    deadline = time.time() + a.timeout_s

    def read():
        """Prints what arrived; the statuses among it."""
        statuses = []
        for topic, ty, cls, reader in readers:
            for m in reader.take(N=20):
                if isinstance(m, cls):
                    print(json.dumps({"topic": topic, "type": ty, "msg": to_json(m)}), flush=True)
                    if cls is CommandStatus:
                        statuses.append(m)
        return statuses

    while not (writer.get_matched_subscriptions() and all(r.get_matched_publications() for *_, r in readers)):
        if time.time() > deadline:
            print("command_client: llm_bridge's /o3dsim/command reader or status writer never matched",
                  file=sys.stderr)
            sys.exit(1)
        time.sleep(0.02)
    print("MATCHED", flush=True)
    # The writer has matched the bridge's reader; give the bridge the same time to match ours.
    time.sleep(0.5)

    for text in a.commands:
        writer.write(String(data=text))
        done = False
        while not done:
            if time.time() > deadline:
                print(f"command_client: no final state for {text!r} before the timeout", file=sys.stderr)
                sys.exit(1)
            done = any(s.command == text and s.state in FINAL_STATES for s in read())
            time.sleep(0.005)
    end = time.time() + a.linger_s
    while time.time() < end:
        read()
        time.sleep(0.005)


if __name__ == "__main__":
    main()
