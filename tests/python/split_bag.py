#!/usr/bin/env python3
"""Splits one rosbag2 MCAP file into a rosbag2 bag folder of N .mcap files by log time, as
`ros2 bag record --max-bag-duration` would, with the `mcap` package (an independent writer), and
writes its metadata.yaml (rosbag2_bagfile_information version 9).

Usage: split_bag.py IN.mcap OUT_DIR [--parts N] [--storage ID] [--missing] [--interleave]

--interleave: message k goes to file k % N, so the files overlap in time (a reader must merge).

--storage: storage_identifier written to metadata.yaml (default mcap; sqlite3 for the error case).
--missing: also list a file that is not written (OUT_DIR_N.mcap), for the error case.
Prints a JSON summary: files, message counts per file and per topic.
"""
import argparse
import json
import os

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("input")
    ap.add_argument("out")
    ap.add_argument("--parts", type=int, default=2)
    ap.add_argument("--storage", default="mcap")
    ap.add_argument("--missing", action="store_true")
    ap.add_argument("--interleave", action="store_true")
    args = ap.parse_args()

    with open(args.input, "rb") as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        msgs = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=True)]
    if not msgs:
        raise SystemExit("no messages")
    t0, t1 = msgs[0][2].log_time, msgs[-1][2].log_time
    span = max(t1 - t0, 1)
    os.makedirs(args.out, exist_ok=True)
    name = os.path.basename(os.path.normpath(args.out))
    files = [f"{name}_{i}.mcap" for i in range(args.parts)]
    parts = [[] for _ in files]
    for k, (s, c, m) in enumerate(msgs):
        i = k % args.parts if args.interleave else min((m.log_time - t0) * args.parts // span, args.parts - 1)
        parts[i].append((s, c, m))
    counts = {}
    per_file = []
    for fname, part in zip(files, parts):
        with open(os.path.join(args.out, fname), "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
            w.start(profile=profile, library="split_bag.py")
            schemas, channels = {}, {}
            for s, c, m in part:
                if s.id not in schemas:
                    schemas[s.id] = w.register_schema(s.name, s.encoding, s.data)
                if c.id not in channels:
                    channels[c.id] = w.register_channel(c.topic, c.message_encoding, schemas[s.id], c.metadata)
                w.add_message(channels[c.id], m.log_time, m.data, m.publish_time, m.sequence)
                counts.setdefault(c.topic, [s.name, 0])[1] += 1
            w.finish()
        per_file.append(len(part))
    listed = files + ([f"{name}_{args.parts}.mcap"] if args.missing else [])
    topics = "".join(
        f"    - topic_metadata:\n        name: {t}\n        type: {ty}\n        serialization_format: cdr\n"
        f"        offered_qos_profiles: ''\n      message_count: {n}\n"
        for t, (ty, n) in sorted(counts.items())
    )
    with open(os.path.join(args.out, "metadata.yaml"), "w") as f:
        f.write(
            "rosbag2_bagfile_information:\n"
            "  version: 9\n"
            f"  storage_identifier: {args.storage}\n"
            "  duration:\n"
            f"    nanoseconds: {t1 - t0}\n"
            "  starting_time:\n"
            f"    nanoseconds_since_epoch: {t0}\n"
            f"  message_count: {len(msgs)}\n"
            "  topics_with_message_count:\n"
            f"{topics}"
            "  compression_format: ''\n"
            "  compression_mode: ''\n"
            "  relative_file_paths:\n" + "".join(f"    - {p}\n" for p in listed)
        )
    print(json.dumps({"files": files, "per_file": per_file, "topics": {t: n for t, (_, n) in counts.items()}}))


if __name__ == "__main__":
    main()
