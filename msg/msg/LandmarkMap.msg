# A landmark feature map.
std_msgs/Header header          # frame_id: the map frame
Landmark[] landmarks
