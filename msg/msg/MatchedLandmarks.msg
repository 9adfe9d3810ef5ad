# What the EKF localiser matched in one scan.
std_msgs/Header header          # stamp: scan time; frame_id: vehicle/sensor frame
MatchedLandmark[] matches
