# A landmark of the feature map, in the map frame.
uint8 CLASS_UNKNOWN=0
uint8 CLASS_POLE=1
uint8 CLASS_CORNER=2
uint64 id
uint8 landmark_class
geometry_msgs/Point position
