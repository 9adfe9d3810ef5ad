# A prior-map landmark with its predictors (Berrio et al., Section III), its label and its score.
uint64 id                       # candidates (new landmarks) take ids in [2^52, 2^53): a prior map's own landmarks may not use them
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
# Why the landmark is kept or dropped (precedence: operator pins, vanished, not in the map,
# coverage floor, drop cap, score).
uint8 DECISION_UNKNOWN=0           # no selection made yet
uint8 DECISION_KEPT_SCORE=1        # kept by the selection rule or prune mode in force
uint8 DECISION_KEPT_COVERAGE=2     # re-admitted so every stretch of road keeps its coverage floor
uint8 DECISION_KEPT_CAP=3          # kept because the auto selection may drop no more (max_drop_fraction)
uint8 DECISION_KEPT_OPERATOR=4     # pinned by an operator (prune_map keep_ids)
uint8 DECISION_DROPPED_SCORE=5     # dropped by the selection rule or prune mode in force
uint8 DECISION_DROPPED_OPERATOR=6  # pinned by an operator (prune_map drop_ids)
uint8 DECISION_NOT_IN_MAP=7        # known from an earlier prior map, not in the latest one
uint8 DECISION_DROPPED_VANISHED=8  # judged gone from the world (persistence)
uint8 DECISION_PROPOSED=9          # a candidate (new landmark) that meets the proposal rule
uint8 DECISION_ADDED=10            # a candidate accepted into the pruned map
uint8 decision
float64 persistence_probability    # probability the landmark is still there; NaN when not estimated
uint32 sessions_since_observed     # completed sessions since it was last matched
