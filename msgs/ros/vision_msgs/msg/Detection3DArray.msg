# vision_msgs/msg/Detection3DArray (vision_msgs 4.x, ROS 2 Jazzy): fields only.
std_msgs/Header header
Detection3D[] detections
