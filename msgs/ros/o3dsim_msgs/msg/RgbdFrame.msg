# One synchronised, posed RGB-D frame.
std_msgs/Header header
sensor_msgs/Image color
sensor_msgs/Image depth
sensor_msgs/CameraInfo camera_info
# Pose of the camera optical frame in world_frame_id.
string world_frame_id
geometry_msgs/Transform world_from_camera
