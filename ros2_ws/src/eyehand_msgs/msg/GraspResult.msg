# Outcome of one grasp attempt by the grasp node.
std_msgs/Header header
bool success
string outcome                # "grasped", "missed", "dropped", "rejected", "recall_failed", ...
string reason                 # human-readable cause when success is false
GraspPlan plan
float64 lift_height           # m, brick height gain after lifting (from the gripper's view)
