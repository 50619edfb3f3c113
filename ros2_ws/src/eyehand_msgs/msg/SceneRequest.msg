# Request to reset the experiment scene.
uint32 seed                   # scene seed: object layout and colours
uint32 num_objects            # objects besides the brick; 0 = the simulator's default
bool place_brick              # true: put the brick at brick_x, brick_y, brick_yaw
float64 brick_x               # m, world frame
float64 brick_y               # m
float64 brick_yaw             # rad
uint32 request_id             # echoed by the SceneState of the scene this makes (0: none given)
