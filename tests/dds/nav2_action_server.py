#!/usr/bin/env python3
"""Independent DDS peer: a Nav2-like `navigate_to_pose` action server on Cyclone DDS (PyPI
`cyclonedds`), in the wire layout of rmw_cyclonedds_cpp.

The types are written here from the ROS 2 interface definitions (nav2_msgs/action/NavigateToPose,
action_msgs, unique_identifier_msgs, geometry_msgs, builtin_interfaces), as rosidl maps them to
DDS (`pkg::action::dds_::Name_`), not from o3dsim's Rust types (the common ones in ros_idl.py). A ROS 2 action is three services
and two topics under `<action>/_action/`:

  rq/navigate_to_pose/_action/send_goalRequest    nav2_msgs::action::dds_::NavigateToPose_SendGoal_Request_
  rr/navigate_to_pose/_action/send_goalReply      nav2_msgs::action::dds_::NavigateToPose_SendGoal_Response_
  rq/navigate_to_pose/_action/get_resultRequest   nav2_msgs::action::dds_::NavigateToPose_GetResult_Request_
  rr/navigate_to_pose/_action/get_resultReply     nav2_msgs::action::dds_::NavigateToPose_GetResult_Response_
  rq/navigate_to_pose/_action/cancel_goalRequest  action_msgs::srv::dds_::CancelGoal_Request_
  rr/navigate_to_pose/_action/cancel_goalReply    action_msgs::srv::dds_::CancelGoal_Response_
  rt/navigate_to_pose/_action/feedback            nav2_msgs::action::dds_::NavigateToPose_FeedbackMessage_
  rt/navigate_to_pose/_action/status              action_msgs::msg::dds_::GoalStatusArray_

rmw_cyclonedds_cpp carries no request id in inline QoS: every request and reply sample starts
with its `cdds_request_header_t { uint64_t guid; int64_t seq; }` (serdata.hpp), ahead of the
service's own fields, and the server copies the request's header into its reply. So each
request/reply struct below begins with `header_guid: uint64, header_seq: int64`, and replies
echo both unchanged. (ros2-client 0.12 writes `seq` as int32 high + uint32 low, so read as
rmw_cyclonedds' little-endian int64 its request n shows as n << 32; echoing keeps the bytes,
so request/reply matching works either way. `header_seq` in the goal line shows what came.)

Prints `MATCHED` once the client's send_goal and get_result request writers and reply readers
are matched, then per goal one JSON line
  {"event": "goal", "goal_id": "<hex>", "x": ..., "y": ..., "z": ..., "yaw": ..., "frame_id": "map",
   "behavior_tree": "", "header_seq": <seq as int64 per rmw_cyclonedds>}
and per result sent {"event": "result", "goal_id": ..., "status": 4, "layout": "jazzy"}.
Results are STATUS_SUCCEEDED (4) `--drive-s` after the goal was accepted, in the NavigateToPose
result layout `--result-layout`: jazzy (uint16 error_code, string error_msg) or humble (empty
result: rosidl's `uint8 structure_needs_at_least_one_member`). Exits 0 once `--count` results were
sent (after a short linger so the reply is delivered), 1 on timeout.

Run inside `shared/tools/netns-lo` only. Usage:
  nav2_action_server.py [--domain N] [--action /navigate_to_pose] [--result-layout jazzy|humble]
                        [--count 1] [--drive-s 0.2] [--timeout-s 40]
"""
import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import ros_idl

ros_idl.loopback_only("nav2_action_server.py")
from ros_idl import (UUID, DataReader, DataWriter, DomainParticipant, Duration, IdlStruct, PoseStamped,  # noqa: E402
                     Quaternion, Time, Topic, float32, int8, int16, int64, latched_qos, reliable_qos, sequence,
                     time_from_ns, uint8, uint16, uint64)

# action_msgs/msg/GoalStatus constants
STATUS_ACCEPTED = 1
STATUS_EXECUTING = 2
STATUS_SUCCEEDED = 4
STATUS_CANCELED = 5
# action_msgs/srv/CancelGoal return codes
ERROR_NONE = 0
ERROR_UNKNOWN_GOAL_ID = 2


# --- action_msgs -----------------------------------------------------------------------------
@dataclass
class GoalInfo(IdlStruct, typename="action_msgs::msg::dds_::GoalInfo_"):
    goal_id: UUID
    stamp: Time


@dataclass
class GoalStatus(IdlStruct, typename="action_msgs::msg::dds_::GoalStatus_"):
    goal_info: GoalInfo
    status: int8


@dataclass
class GoalStatusArray(IdlStruct, typename="action_msgs::msg::dds_::GoalStatusArray_"):
    status_list: sequence[GoalStatus]


@dataclass
class CancelGoalRequest(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Request_"):
    header_guid: uint64
    header_seq: int64
    goal_info: GoalInfo


@dataclass
class CancelGoalResponse(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Response_"):
    header_guid: uint64
    header_seq: int64
    return_code: int8
    goals_canceling: sequence[GoalInfo]


# --- nav2_msgs/action/NavigateToPose ---------------------------------------------------------
@dataclass
class NavigateToPoseGoal(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Goal_"):
    pose: PoseStamped
    behavior_tree: str


@dataclass
class NavigateToPoseResultJazzy(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Result_"):
    error_code: uint16
    error_msg: str


@dataclass
class NavigateToPoseResultHumble(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Result_"):
    # Humble's result is empty; rosidl gives an empty struct this one placeholder member.
    structure_needs_at_least_one_member: uint8


@dataclass
class NavigateToPoseFeedback(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Feedback_"):
    current_pose: PoseStamped
    navigation_time: Duration
    estimated_time_remaining: Duration
    number_of_recoveries: int16
    distance_remaining: float32


@dataclass
class SendGoalRequest(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Request_"):
    header_guid: uint64
    header_seq: int64
    goal_id: UUID
    goal: NavigateToPoseGoal


@dataclass
class SendGoalResponse(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Response_"):
    header_guid: uint64
    header_seq: int64
    accepted: bool
    stamp: Time


@dataclass
class GetResultRequest(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Request_"):
    header_guid: uint64
    header_seq: int64
    goal_id: UUID


@dataclass
class GetResultResponseJazzy(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Response_"):
    header_guid: uint64
    header_seq: int64
    status: int8
    result: NavigateToPoseResultJazzy


@dataclass
class GetResultResponseHumble(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Response_"):
    header_guid: uint64
    header_seq: int64
    status: int8
    result: NavigateToPoseResultHumble


@dataclass
class FeedbackMessage(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_FeedbackMessage_"):
    goal_id: UUID
    feedback: NavigateToPoseFeedback


def now() -> Time:
    return time_from_ns(time.time_ns())


def yaw_of(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def main():
    ap = argparse.ArgumentParser()
    ros_idl.add_domain_arg(ap)
    ap.add_argument("--action", default="/navigate_to_pose")
    ap.add_argument("--result-layout", choices=["jazzy", "humble"], default="jazzy")
    ap.add_argument("--count", type=int, default=1, help="exit 0 after this many results")
    ap.add_argument("--drive-s", type=float, default=0.2, help="succeed this long after accepting")
    ap.add_argument("--timeout-s", type=float, default=40.0)
    a = ap.parse_args()

    base = a.action.rstrip("/") + "/_action/"
    dp = DomainParticipant(a.domain)
    # As rclcpp's action server: services reliable/volatile, status latched (transient local); XCDR1.
    service = reliable_qos(xcdr1=True)
    latched = latched_qos(xcdr1=True)

    def server(srv, req_ty, resp_ty):
        r = DataReader(dp, Topic(dp, "rq" + base + srv + "Request", req_ty), qos=service)
        w = DataWriter(dp, Topic(dp, "rr" + base + srv + "Reply", resp_ty), qos=service)
        return r, w

    humble = a.result_layout == "humble"
    goal_r, goal_w = server("send_goal", SendGoalRequest, SendGoalResponse)
    result_r, result_w = server(
        "get_result", GetResultRequest, GetResultResponseHumble if humble else GetResultResponseJazzy)
    cancel_r, cancel_w = server("cancel_goal", CancelGoalRequest, CancelGoalResponse)
    feedback_w = DataWriter(dp, Topic(dp, "rt" + base + "feedback", FeedbackMessage), qos=service)
    status_w = DataWriter(dp, Topic(dp, "rt" + base + "status", GoalStatusArray), qos=latched)

    goals = {}  # uuid bytes -> {"info": GoalInfo, "t0": accepted at, "status": int, "pose": PoseStamped}
    pending = []  # (GetResultRequest) waiting for their goal to finish

    def publish_status():
        status_w.write(GoalStatusArray(status_list=[
            GoalStatus(goal_info=g["info"], status=g["status"]) for g in goals.values()]))

    def emit(d):
        print(json.dumps(d), flush=True)

    deadline = time.time() + a.timeout_s
    matched = False
    sent = 0
    while time.time() < deadline and sent < a.count:
        if not matched and all(len(r.get_matched_publications()) > 0 for r in (goal_r, result_r)) \
                and all(len(w.get_matched_subscriptions()) > 0 for w in (goal_w, result_w)):
            matched = True
            print("MATCHED", flush=True)
        for req in goal_r.take(N=10):
            if not isinstance(req, SendGoalRequest):
                continue
            gid = bytes(req.goal_id.uuid)
            stamp = now()
            p = req.goal.pose
            goals[gid] = {"info": GoalInfo(goal_id=UUID(uuid=list(gid)), stamp=stamp), "t0": time.time(),
                          "status": STATUS_EXECUTING, "pose": p}
            emit({"event": "goal", "goal_id": gid.hex(), "x": p.pose.position.x, "y": p.pose.position.y,
                  "z": p.pose.position.z, "yaw": yaw_of(p.pose.orientation), "frame_id": p.header.frame_id,
                  "behavior_tree": req.goal.behavior_tree, "header_seq": req.header_seq})
            goal_w.write(SendGoalResponse(header_guid=req.header_guid, header_seq=req.header_seq,
                                          accepted=True, stamp=stamp))
            publish_status()
            feedback_w.write(FeedbackMessage(goal_id=UUID(uuid=list(gid)), feedback=NavigateToPoseFeedback(
                current_pose=p, navigation_time=Duration(0, 0), estimated_time_remaining=Duration(0, 0),
                number_of_recoveries=0, distance_remaining=1.0)))
        for req in cancel_r.take(N=10):
            if not isinstance(req, CancelGoalRequest):
                continue
            target = bytes(req.goal_info.goal_id.uuid)
            canceling = []
            for gid, g in goals.items():
                if (target == bytes(16) or target == gid) and g["status"] == STATUS_EXECUTING:
                    g["status"] = STATUS_CANCELED
                    canceling.append(g["info"])
            cancel_w.write(CancelGoalResponse(header_guid=req.header_guid, header_seq=req.header_seq,
                                              return_code=ERROR_NONE if canceling else ERROR_UNKNOWN_GOAL_ID,
                                              goals_canceling=canceling))
            emit({"event": "cancel", "goal_id": target.hex(), "canceled": len(canceling)})
            publish_status()
        for req in result_r.take(N=10):
            if isinstance(req, GetResultRequest):
                pending.append(req)
        still = []
        for req in pending:
            gid = bytes(req.goal_id.uuid)
            g = goals.get(gid)
            if g is None or (g["status"] == STATUS_EXECUTING and time.time() - g["t0"] < a.drive_s):
                still.append(req)
                continue
            if g["status"] == STATUS_EXECUTING:
                g["status"] = STATUS_SUCCEEDED
                publish_status()
            if humble:
                resp = GetResultResponseHumble(header_guid=req.header_guid, header_seq=req.header_seq,
                                               status=g["status"],
                                               result=NavigateToPoseResultHumble(structure_needs_at_least_one_member=0))
            else:
                resp = GetResultResponseJazzy(header_guid=req.header_guid, header_seq=req.header_seq,
                                              status=g["status"],
                                              result=NavigateToPoseResultJazzy(error_code=0, error_msg=""))
            result_w.write(resp)
            emit({"event": "result", "goal_id": gid.hex(), "status": g["status"], "layout": a.result_layout})
            sent += 1
        pending = still
        time.sleep(0.005)
    if sent < a.count:
        print(f"nav2_action_server: {sent} of {a.count} results before the timeout (matched: {matched})",
              file=sys.stderr)
        sys.exit(1)
    time.sleep(1.0)  # let the reliable reply reach the client before the participant goes


if __name__ == "__main__":
    main()
