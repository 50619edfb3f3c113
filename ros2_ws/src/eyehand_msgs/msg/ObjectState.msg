# Ground truth of one object on the table (evaluation only).
string name
string colour                 # colour category, e.g. "red"
string shape                  # "brick", "box", "cylinder", ...
geometry_msgs/Pose pose       # world frame
float64[3] size               # m, bounding box extents
