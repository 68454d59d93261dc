uint32 id
string label
float32 label_confidence
geometry_msgs/Point centroid
geometry_msgs/Point aabb_min
geometry_msgs/Point aabb_max
geometry_msgs/Pose obb_pose
geometry_msgs/Vector3 obb_size
uint32 num_points
uint32 num_detections
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
