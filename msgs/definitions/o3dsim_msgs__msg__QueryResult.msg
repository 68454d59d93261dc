std_msgs/Header header
string query
string embedding_space
uint32[] ids
float32[] scores
string[] labels
bool matched
string message
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
