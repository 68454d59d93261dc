#!/usr/bin/env python3
"""Independent DDS peer: a client of o3dsim's services on Cyclone DDS (PyPI `cyclonedds`), in the
wire layout of rmw_cyclonedds_cpp (the nodes run with `service_mapping:=cyclone`).

The types are written here from the ROS 2 interface definitions in
msgs/ros/o3dsim_msgs/srv/{LoadMap,Query,SaveMap}.srv, as rosidl maps them to DDS
(`o3dsim_msgs::srv::dds_::Name_Request_` / `Name_Response_`), not from o3dsim's Rust types. A
service `/a/b` is two topics:

  rq/a/bRequest   o3dsim_msgs::srv::dds_::<Srv>_Request_
  rr/a/bReply     o3dsim_msgs::srv::dds_::<Srv>_Response_

rmw_cyclonedds_cpp carries no request id in inline QoS: every request and reply sample starts
with its `cdds_request_header_t { uint64_t guid; int64_t seq; }` (serdata.hpp), ahead of the
service's own fields, and the server copies the request's header into its reply. This client
picks a random `guid`, numbers its requests 1, 2, ... and takes only the reply whose header is
its own (guid and seq), as rmw_cyclonedds' client does.

Subcommands (the service name defaults to the node's default name):
  load_map PATH          o3dsim_msgs/srv/LoadMap  on /o3dsim_map_server/load_map
  query TEXT [--top-k K] o3dsim_msgs/srv/Query    on /o3dsim/query
  save_map PATH          o3dsim_msgs/srv/SaveMap  on /map_builder/save_map (the map_builder node's ~/save_map)

It waits until the request writer and the reply reader are matched, sends the request, and
resends it (a new seq) every `--retry-s` until a reply comes (a node may match before it
serves, and the first request may precede the server's discovery of the reply reader). Prints
the reply as one JSON line: the service's fields plus
  {"service": "<name>", "srv": "LoadMap", "header_seq": <seq of the answered request>, "attempts": n}
and exits 0; exits 1 (a line on stderr) when no reply came within `--timeout-s`.

Run inside `shared/tools/netns-lo` only. Usage:
  service_client.py [--domain N] [--service NAME] [--timeout-s 30] [--retry-s 2] SUBCOMMAND ...
"""
import argparse
import json
import random
import sys
import time
from dataclasses import dataclass

import ros_idl

ros_idl.loopback_only("service_client.py")
from ros_idl import (DataReader, DataWriter, DomainParticipant, IdlStruct, Topic, float32, int64,  # noqa: E402
                     reliable_qos, sequence, uint32, uint64)


# --- o3dsim_msgs/srv/LoadMap: string path --- bool success, string message --------------------
@dataclass
class LoadMapRequest(IdlStruct, typename="o3dsim_msgs::srv::dds_::LoadMap_Request_"):
    header_guid: uint64
    header_seq: int64
    path: str


@dataclass
class LoadMapResponse(IdlStruct, typename="o3dsim_msgs::srv::dds_::LoadMap_Response_"):
    header_guid: uint64
    header_seq: int64
    success: bool
    message: str


# --- o3dsim_msgs/srv/Query: string text, uint32 top_k ---
#     uint32[] ids, float32[] scores, string[] labels, bool matched, string message -------------
@dataclass
class QueryRequest(IdlStruct, typename="o3dsim_msgs::srv::dds_::Query_Request_"):
    header_guid: uint64
    header_seq: int64
    text: str
    top_k: uint32


@dataclass
class QueryResponse(IdlStruct, typename="o3dsim_msgs::srv::dds_::Query_Response_"):
    header_guid: uint64
    header_seq: int64
    ids: sequence[uint32]
    scores: sequence[float32]
    labels: sequence[str]
    matched: bool
    message: str


# --- o3dsim_msgs/srv/SaveMap: string path --- bool success, string message --------------------
@dataclass
class SaveMapRequest(IdlStruct, typename="o3dsim_msgs::srv::dds_::SaveMap_Request_"):
    header_guid: uint64
    header_seq: int64
    path: str


@dataclass
class SaveMapResponse(IdlStruct, typename="o3dsim_msgs::srv::dds_::SaveMap_Response_"):
    header_guid: uint64
    header_seq: int64
    success: bool
    message: str


# subcommand -> (srv name, default service, request type, response type, reply fields)
SERVICES = {
    "load_map": ("LoadMap", "/o3dsim_map_server/load_map", LoadMapRequest, LoadMapResponse,
                 ("success", "message")),
    "query": ("Query", "/o3dsim/query", QueryRequest, QueryResponse,
              ("ids", "scores", "labels", "matched", "message")),
    "save_map": ("SaveMap", "/map_builder/save_map", SaveMapRequest, SaveMapResponse,
                 ("success", "message")),
}


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--service", default=None, help="service name (default: the node's default)")
    ap.add_argument("--timeout-s", type=float, default=30.0, help="exit 1 without a reply by then")
    ap.add_argument("--retry-s", type=float, default=2.0, help="resend an unanswered request after this")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("load_map", help="o3dsim_msgs/srv/LoadMap (empty path = reload)")
    p.add_argument("path")
    p = sub.add_parser("query", help="o3dsim_msgs/srv/Query")
    p.add_argument("text")
    p.add_argument("--top-k", type=int, default=3)
    p = sub.add_parser("save_map", help="o3dsim_msgs/srv/SaveMap (empty path = the node's map_path)")
    p.add_argument("path")
    a = ap.parse_args()

    srv, default_name, req_ty, resp_ty, fields = SERVICES[a.cmd]
    name = "/" + (a.service or default_name).strip("/")
    dp = DomainParticipant(a.domain)
    # As rclcpp's service clients: reliable, volatile, keep last 10; XCDR1 (what rmw_cyclonedds writes).
    qos = reliable_qos(xcdr1=True)
    writer = DataWriter(dp, Topic(dp, "rq" + name + "Request", req_ty), qos=qos)
    reader = DataReader(dp, Topic(dp, "rr" + name + "Reply", resp_ty), qos=qos)

    guid = random.getrandbits(64)
    deadline = time.time() + a.timeout_s

    def request(seq):
        if a.cmd == "query":
            return QueryRequest(header_guid=guid, header_seq=seq, text=a.text, top_k=a.top_k)
        return req_ty(header_guid=guid, header_seq=seq, path=a.path)

    if not ros_idl.wait_matched(writer, reader, deadline):
        print(f"service_client: no server on {name} ({srv}) within {a.timeout_s} s", file=sys.stderr)
        sys.exit(1)

    def ours(r, seq):  # not another client's reply, nor a non-sample
        return isinstance(r, resp_ty) and r.header_guid == guid and 1 <= r.header_seq <= seq

    r, seq = ros_idl.call_until_reply(writer, reader, deadline, a.retry_s, request, ours)
    if r is None:
        print(f"service_client: no {srv} reply on {name} within {a.timeout_s} s ({seq} requests sent)",
              file=sys.stderr)
        sys.exit(1)
    out = {"service": name, "srv": srv}
    for f in fields:
        v = getattr(r, f)
        out[f] = list(v) if isinstance(v, (list, tuple)) else v
    out["header_seq"] = r.header_seq
    out["attempts"] = seq
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
