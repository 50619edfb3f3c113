# Ground truth of the scene after a reset (read only by evaluation code).
std_msgs/Header header
uint32 seed
uint32 request_id             # of the SceneRequest that made this scene (0: the start-up scene or none given)
geometry_msgs/Pose brick_pose
ObjectState[] objects
uint32 arm_contacts           # times the arm touched the brick or the table with the gripper open since the scene was built
