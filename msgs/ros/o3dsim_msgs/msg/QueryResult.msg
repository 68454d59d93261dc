# Ranked answer of a text query against the map's instances, best first.
std_msgs/Header header
string query
# Embedding space used: "clip" or "text" (label embeddings).
string embedding_space
uint32[] ids
float32[] scores
string[] labels
# False when no instance passed the absolute score threshold.
bool matched
string message
