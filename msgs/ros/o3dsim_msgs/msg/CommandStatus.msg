# Progress and outcome of one language command.
uint8 RECEIVED=0
uint8 PARSED=1
uint8 EXECUTING=2
uint8 SUCCEEDED=3
uint8 FAILED=4
uint8 NEEDS_CLARIFICATION=5
uint8 CANCELED=6
uint8 REJECTED=7
std_msgs/Header header
uint64 command_id
string command
uint8 state
# The typed program (JSON) the command was translated into; empty when parsing failed.
string program
# 1-based index of the running step and the step count.
uint32 step
uint32 num_steps
# Chosen instance, -1 when none.
int64 instance_id
string instance_label
geometry_msgs/PoseStamped goal
# What happened, in words: the choice and why, or what went wrong.
string message
