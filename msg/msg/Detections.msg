# What the feature detector saw in one scan, unassociated (clutter included).
# The simulator's sensor sits at the vehicle origin, so its sensor frame is the vehicle frame
# that MatchedLandmarks carries (base_link).
std_msgs/Header header          # stamp: scan time; frame_id: the sensor frame
Detection[] detections
