# One object instance of an O3D-SIM map, in the frame of the enclosing header (z up, metres).
uint32 id
# Most voted label and the share of detections that voted for it (0..1).
string label
float32 label_confidence
geometry_msgs/Point centroid
# Axis-aligned box corners.
geometry_msgs/Point aabb_min
geometry_msgs/Point aabb_max
# Oriented box: centre and orientation, and full side lengths.
geometry_msgs/Pose obb_pose
geometry_msgs/Vector3 obb_size
uint32 num_points
uint32 num_detections
