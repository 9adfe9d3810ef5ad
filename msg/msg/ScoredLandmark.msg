# A prior-map landmark with its predictors (Berrio et al., Section III), its label and its score.
uint64 id
uint8 landmark_class            # Landmark.CLASS_*
geometry_msgs/Point position    # in the map frame
float64 score                   # predicted robustness score
bool kept                       # selected by the threshold or prune mode in force
uint32 detections               # n_F: number of matches
float64 spanned_angle_deg       # detected spanned angle
float64 track_length_m          # Ml: sum of max range per bearing bin times bin width
float64 detection_area_m2       # Ma: half the sum of squared max ranges times bin width
float64 possible_spanned_angle_deg  # bearings swept by the trajectory within the radius
float64 concentration_ratio     # Cr: max neighbour distance / sum of neighbour distances
float64 distance_observed_m     # distance driven while observing (the baseline's score)
uint32 sessions_observed
uint32 sessions_exposed
float64 empirical_probability   # the label; NaN when the landmark was never exposed
