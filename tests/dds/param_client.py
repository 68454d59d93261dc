#!/usr/bin/env python3
"""Independent DDS peer: a client of a node's ROS 2 parameter services on Cyclone DDS (PyPI
`cyclonedds`), what `ros2 param list/get/set/describe` ask.

The types are written here from the ROS 2 interface definitions of rcl_interfaces (Jazzy)
  srv/ListParameters.srv      string[] prefixes, uint64 depth --- ListParametersResult result
  srv/GetParameters.srv       string[] names --- ParameterValue[] values
  srv/GetParameterTypes.srv   string[] names --- uint8[] types
  srv/SetParameters.srv       Parameter[] parameters --- SetParametersResult[] results
  srv/DescribeParameters.srv  string[] names --- ParameterDescriptor[] descriptors
  msg/ListParametersResult.msg, Parameter.msg, ParameterValue.msg, SetParametersResult.msg,
  msg/ParameterDescriptor.msg, FloatingPointRange.msg, IntegerRange.msg
as rosidl maps them to DDS (`rcl_interfaces::srv::dds_::Name_Request_` / `Name_Response_`,
`rcl_interfaces::msg::dds_::Name_`), not from o3dsim's or ros2-client's Rust types. A service
`/node/get_parameters` is two topics:

  rq/node/get_parametersRequest   rcl_interfaces::srv::dds_::GetParameters_Request_
  rr/node/get_parametersReply     rcl_interfaces::srv::dds_::GetParameters_Response_

Mapping: ros2-client 0.12 serves its built-in parameter services in the *enhanced* mapping
only (rmw_fastrtps_cpp's layout; `ServiceMapping::Enhanced` is hard-coded in
`Node::spinner`): the payload is the request or response alone, no header, and the request id
travels as the RTPS related_sample_identity (the server falls back to the request sample's own
writer GUID and sequence number when, as here, the client sends none). This client therefore
writes bare requests and takes the first reply that arrives after a request; it sends one
request at a time (so a reply cannot be confused with another of its requests) and resends an
unanswered one every `--retry-s` (the server may match before it serves). Run it alone on its
domain: without a header, another client's replies could not be told apart.

Subcommands (the node defaults to /o3dsim_map_server):
  list [--prefix P]... [--depth D]
  get NAME...
  types NAME...
  set NAME VALUE [--type bool|int|double|string|bool_array|int_array|double_array|string_array]
      (without --type, VALUE is typed as `ros2 param set` does: YAML true/false, integer,
       float, [list], else string)
  describe NAME...
Prints one JSON line: {"node": ..., "service": ..., "attempts": n, ...the reply...}, values as
{"type": <ParameterType number>, "value": <the field of that type>}; exits 0. Exits 1 (a line
on stderr) when no reply came within `--timeout-s`.

Run inside `shared/tools/netns-lo` only. Usage:
  param_client.py [--domain N] [--node /NAME] [--timeout-s 30] [--retry-s 2] SUBCOMMAND ...
"""
import argparse
import json
import sys
import time
from dataclasses import dataclass, field

import ros_idl

ros_idl.loopback_only("param_client.py")
from ros_idl import (DataReader, DataWriter, DomainParticipant, IdlStruct, Topic, float64, int64,  # noqa: E402
                     reliable_qos, sequence, uint8, uint64)

# rcl_interfaces/msg/ParameterType.msg
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = range(10)


# --- rcl_interfaces/msg ---------------------------------------------------------------------
@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8 = 0
    bool_value: bool = False
    integer_value: int64 = 0
    double_value: float64 = 0.0
    string_value: str = ""
    byte_array_value: sequence[uint8] = field(default_factory=list)
    bool_array_value: sequence[bool] = field(default_factory=list)
    integer_array_value: sequence[int64] = field(default_factory=list)
    double_array_value: sequence[float64] = field(default_factory=list)
    string_array_value: sequence[str] = field(default_factory=list)


@dataclass
class Parameter(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str
    value: ParameterValue


@dataclass
class SetParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool
    reason: str


@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: sequence[str]
    prefixes: sequence[str]


@dataclass
class FloatingPointRange(IdlStruct, typename="rcl_interfaces::msg::dds_::FloatingPointRange_"):
    from_value: float64
    to_value: float64
    step: float64


@dataclass
class IntegerRange(IdlStruct, typename="rcl_interfaces::msg::dds_::IntegerRange_"):
    from_value: int64
    to_value: int64
    step: uint64


@dataclass
class ParameterDescriptor(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterDescriptor_"):
    name: str
    type: uint8
    description: str
    additional_constraints: str
    read_only: bool
    dynamic_typing: bool
    floating_point_range: sequence[FloatingPointRange, 1]
    integer_range: sequence[IntegerRange, 1]


# --- rcl_interfaces/srv ---------------------------------------------------------------------
@dataclass
class ListParametersRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Request_"):
    prefixes: sequence[str]
    depth: uint64


@dataclass
class ListParametersResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Response_"):
    result: ListParametersResult


@dataclass
class GetParametersRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Request_"):
    names: sequence[str]


@dataclass
class GetParametersResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Response_"):
    values: sequence[ParameterValue]


@dataclass
class GetParameterTypesRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameterTypes_Request_"):
    names: sequence[str]


@dataclass
class GetParameterTypesResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameterTypes_Response_"):
    types: sequence[uint8]


@dataclass
class SetParametersRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Request_"):
    parameters: sequence[Parameter]


@dataclass
class SetParametersResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Response_"):
    results: sequence[SetParametersResult]


@dataclass
class DescribeParametersRequest(IdlStruct, typename="rcl_interfaces::srv::dds_::DescribeParameters_Request_"):
    names: sequence[str]


@dataclass
class DescribeParametersResponse(IdlStruct, typename="rcl_interfaces::srv::dds_::DescribeParameters_Response_"):
    descriptors: sequence[ParameterDescriptor]


def value_json(v):
    """{"type": n, "value": the field of that type} of a ParameterValue."""
    fields = {BOOL: "bool_value", INTEGER: "integer_value", DOUBLE: "double_value", STRING: "string_value",
              BYTE_ARRAY: "byte_array_value", BOOL_ARRAY: "bool_array_value",
              INTEGER_ARRAY: "integer_array_value", DOUBLE_ARRAY: "double_array_value",
              STRING_ARRAY: "string_array_value"}
    f = fields.get(v.type)
    val = None if f is None else getattr(v, f)
    return {"type": v.type, "value": list(val) if isinstance(val, (list, tuple, bytes)) else val}


def infer_value(text, forced):
    """A ParameterValue from the command line, typed as `ros2 param set` does (or as forced)."""
    def scalar(s):
        low = s.strip().lower()
        if low in ("true", "false"):
            return BOOL, low == "true"
        try:
            return INTEGER, int(s)
        except ValueError:
            pass
        try:
            return DOUBLE, float(s)
        except ValueError:
            return STRING, s

    if forced:
        kinds = {"bool": BOOL, "int": INTEGER, "double": DOUBLE, "string": STRING, "bool_array": BOOL_ARRAY,
                 "int_array": INTEGER_ARRAY, "double_array": DOUBLE_ARRAY, "string_array": STRING_ARRAY}
        t = kinds[forced]
        if t == BOOL:
            return ParameterValue(type=t, bool_value=text.strip().lower() == "true")
        if t == INTEGER:
            return ParameterValue(type=t, integer_value=int(text))
        if t == DOUBLE:
            return ParameterValue(type=t, double_value=float(text))
        if t == STRING:
            return ParameterValue(type=t, string_value=text)
        items = json.loads(text)
        key = {BOOL_ARRAY: "bool_array_value", INTEGER_ARRAY: "integer_array_value",
               DOUBLE_ARRAY: "double_array_value", STRING_ARRAY: "string_array_value"}[t]
        return ParameterValue(type=t, **{key: items})
    if text.strip().startswith("["):
        items = [scalar(s.strip().strip("'\"")) for s in text.strip()[1:-1].split(",") if s.strip()]
        kinds = {k for k, _ in items}
        vals = [v for _, v in items]
        if kinds == {BOOL}:
            return ParameterValue(type=BOOL_ARRAY, bool_array_value=vals)
        if kinds == {INTEGER}:
            return ParameterValue(type=INTEGER_ARRAY, integer_array_value=vals)
        if kinds <= {INTEGER, DOUBLE} and kinds:
            return ParameterValue(type=DOUBLE_ARRAY, double_array_value=[float(v) for v in vals])
        return ParameterValue(type=STRING_ARRAY, string_array_value=[str(v) for v in vals])
    t, v = scalar(text)
    key = {BOOL: "bool_value", INTEGER: "integer_value", DOUBLE: "double_value", STRING: "string_value"}[t]
    return ParameterValue(type=t, **{key: v})


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--node", default="/o3dsim_map_server", help="fully qualified node name")
    ap.add_argument("--timeout-s", type=float, default=30.0, help="exit 1 without a reply by then")
    ap.add_argument("--retry-s", type=float, default=2.0, help="resend an unanswered request after this")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("list")
    p.add_argument("--prefix", action="append", default=[])
    p.add_argument("--depth", type=int, default=0)
    for c in ("get", "types", "describe"):
        sub.add_parser(c).add_argument("names", nargs="+")
    p = sub.add_parser("set")
    p.add_argument("name")
    p.add_argument("value")
    p.add_argument("--type", default=None,
                   choices=["bool", "int", "double", "string", "bool_array", "int_array", "double_array",
                            "string_array"])
    a = ap.parse_args()

    node = "/" + a.node.strip("/")
    if a.cmd == "list":
        srv, req, resp_ty = "list_parameters", ListParametersRequest(prefixes=a.prefix, depth=a.depth), \
            ListParametersResponse
    elif a.cmd == "get":
        srv, req, resp_ty = "get_parameters", GetParametersRequest(names=a.names), GetParametersResponse
    elif a.cmd == "types":
        srv, req, resp_ty = "get_parameter_types", GetParameterTypesRequest(names=a.names), \
            GetParameterTypesResponse
    elif a.cmd == "describe":
        srv, req, resp_ty = "describe_parameters", DescribeParametersRequest(names=a.names), \
            DescribeParametersResponse
    else:
        value = infer_value(a.value, a.type)
        srv, req, resp_ty = "set_parameters", \
            SetParametersRequest(parameters=[Parameter(name=a.name, value=value)]), SetParametersResponse
    service = f"{node}/{srv}"

    dp = DomainParticipant(a.domain)
    # As rclcpp's service clients: reliable, volatile, keep last 10; XCDR1 (what rmw_fastrtps writes).
    qos = reliable_qos(xcdr1=True)
    writer = DataWriter(dp, Topic(dp, "rq" + service + "Request", type(req)), qos=qos)
    reader = DataReader(dp, Topic(dp, "rr" + service + "Reply", resp_ty), qos=qos)

    deadline = time.time() + a.timeout_s
    if not ros_idl.wait_matched(writer, reader, deadline):
        print(f"param_client: no server on {service} within {a.timeout_s} s", file=sys.stderr)
        sys.exit(1)

    r, attempts = ros_idl.call_until_reply(writer, reader, deadline, a.retry_s, lambda n: req,
                                           lambda r, n: isinstance(r, resp_ty))
    if r is None:
        print(f"param_client: no reply on {service} within {a.timeout_s} s ({attempts} requests sent)",
              file=sys.stderr)
        sys.exit(1)
    out = {"node": node, "service": service, "attempts": attempts}
    if a.cmd == "list":
        out["names"] = list(r.result.names)
        out["prefixes"] = list(r.result.prefixes)
    elif a.cmd == "get":
        out["values"] = {n: value_json(v) for n, v in zip(a.names, r.values)}
        out["count"] = len(r.values)
    elif a.cmd == "types":
        out["types"] = dict(zip(a.names, list(r.types)))
    elif a.cmd == "describe":
        out["descriptors"] = [
            {"name": d.name, "type": d.type, "description": d.description,
             "additional_constraints": d.additional_constraints, "read_only": d.read_only,
             "dynamic_typing": d.dynamic_typing,
             "floating_point_range": [[x.from_value, x.to_value, x.step] for x in d.floating_point_range],
             "integer_range": [[x.from_value, x.to_value, x.step] for x in d.integer_range]}
            for d in r.descriptors]
    else:
        out["sent"] = value_json(req.parameters[0].value)
        out["results"] = [{"successful": x.successful, "reason": x.reason} for x in r.results]
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
