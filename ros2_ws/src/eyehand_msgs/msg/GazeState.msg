# Gaze of the pan-tilt stereo head: hardware pan and tilt, software vergence.
std_msgs/Header header
float64 pan       # rad
float64 tilt      # rad
float64 vergence  # rad; simulated by choosing the left/right input regions
