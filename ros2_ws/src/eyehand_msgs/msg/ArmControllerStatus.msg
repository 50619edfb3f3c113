# What the arm controller did with one trajectory on /arm_controller/joint_trajectory.
# The trajectory is named by its header.stamp (trajectory_stamp).

uint8 ACCEPTED=0
uint8 DONE=1
uint8 REJECTED=2
uint8 ABORTED=3

std_msgs/Header header                   # sim time of the event
builtin_interfaces/Time trajectory_stamp # header.stamp of the trajectory concerned
uint8 status                             # ACCEPTED, DONE, REJECTED or ABORTED
string reason                            # why a trajectory was rejected or aborted; empty otherwise
