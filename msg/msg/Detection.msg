# One feature the detector reported in a scan, before any data association.
uint8 landmark_class            # Landmark.CLASS_*: what the detector took it for
geometry_msgs/Point position    # the detection, in the frame of the enclosing header
