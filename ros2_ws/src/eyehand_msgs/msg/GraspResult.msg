# Outcome of one grasp attempt by the grasp node.
std_msgs/Header header
bool success
string outcome                # "grasped", "missed", "dropped", "rejected", "recall_failed", ...
string reason                 # human-readable cause when success is false
GraspPlan plan
float64 lift_height           # m, brick height gain after lifting (from the gripper's view)
uint32 recalls                # recalls of the eye-arm model in this attempt (another unit's after a refusal)
uint32 refusals               # approach trajectories the arm controller refused in this attempt
