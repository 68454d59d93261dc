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
string program
uint32 step
uint32 num_steps
int64 instance_id
string instance_label
geometry_msgs/PoseStamped goal
string message
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/PoseStamped
std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
