# One version of the map as its owner (map_server) serves it, whole: every node that answers
# queries follows the newest version instead of reading a map file of its own. Also what the
# online map_builder hands to map_server (on /o3dsim/map_update).
std_msgs/Header header
# Increases by one with every map map_server serves (0 in map_builder's updates).
uint64 version
# Lower-case hex sha256 of data.
string sha256
# Where the map came from: a file name in the maps folder, or "map_builder".
string source
# Instances in the map (so `ros2 topic echo --no-arr` says what it holds).
uint32 num_instances
# The .o3dsim map file bytes (docs/map_format.md).
uint8[] data
