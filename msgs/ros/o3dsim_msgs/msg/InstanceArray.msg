# All instances of the current map.
std_msgs/Header header
o3dsim_msgs/Instance[] instances
