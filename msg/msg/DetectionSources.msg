# The ground truth of one scan's Detections (simulated data): where each detection came from.
std_msgs/Header header          # stamped like the scan's Detections
# Per detection, in the same order: the prior-map id of its true source; -1 for clutter and
# for objects the prior map does not hold.
int64[] source_ids
