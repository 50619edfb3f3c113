# Outcome of one saccade sequence of the foveation controller.
std_msgs/Header header
bool success              # target centre inside the centre region of both input images
uint32 saccade_count
string goal_colour        # goal category that gated the salience, e.g. "red"
float64 centre_region     # region used, as a fraction of the input image area
float64[2] target_left    # target (x, y) in the left input image, pixels
float64[2] target_right   # target (x, y) in the right input image, pixels
float64 pan               # rad, gaze after the last saccade
float64 tilt              # rad
float64 vergence          # rad
sensor_msgs/Image foveated_image  # the foveated left input image
