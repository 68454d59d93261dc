# vision_msgs/msg/Detection3D (vision_msgs 4.x: no source_cloud since 3.0).
std_msgs/Header header
ObjectHypothesisWithPose[] results
BoundingBox3D bbox
string id
