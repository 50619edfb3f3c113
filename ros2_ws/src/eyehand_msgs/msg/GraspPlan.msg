# Postures recalled by the eye-arm model (abstract recurrent neural network).
std_msgs/Header header
float64[6] pre_grasp_posture  # rad, arm joints 1-6, 60 mm above the grasp
float64[6] grasp_posture      # rad, arm joints 1-6
float64 recall_distance       # smallest normalised Mahalanobis error on the constraint plane
int32 winning_unit            # index of the winning PPCA unit, -1 if none
