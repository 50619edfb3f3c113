# Ground truth of the scene after a reset (read only by evaluation code).
std_msgs/Header header
uint32 seed
geometry_msgs/Pose brick_pose
ObjectState[] objects
