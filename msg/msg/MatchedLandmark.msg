# One detection that the localiser associated with a prior-map landmark.
uint64 landmark_id              # the prior-map landmark this detection was associated with
geometry_msgs/Point observed    # the detection, in the frame of the enclosing header
