# Ground-truth label of each instance id of an instance-id image (simulators).
std_msgs/Header header
uint32[] ids
string[] labels
