# A landmark feature map.
std_msgs/Header header          # frame_id: the map frame
Landmark[] landmarks
# A large map goes out in several messages: the map is whole once parts 0..parts-1 with the
# same header.stamp have arrived. A publisher that sends the map whole leaves both 0.
uint32 part                     # index of this message among the map's parts, from 0
uint32 parts                    # number of messages carrying this map; 0 is read as 1 (whole)
