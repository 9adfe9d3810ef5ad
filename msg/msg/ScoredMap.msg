# The scored prior map and the score model in force.
# A large map goes out in several messages (parts) of spatially coherent landmarks, so that no
# reader's socket buffer overflows: every part carries the same header and model fields, and the
# map is whole once parts 0..parts-1 with the same header.stamp have arrived.
std_msgs/Header header
ScoredLandmark[] landmarks
uint32 part                     # index of this message among the map's parts, from 0
uint32 parts                    # number of messages carrying this map; 0 is read as 1 (whole)
uint32 session_count
string[] predictor_names
float64[] coefficients          # on standardised predictors, order of predictor_names
float64 intercept
float64 elastic_net_alpha       # L1 weight in force (glmnet's alpha)
float64 elastic_net_lambda      # penalty in force ('lambda' is a Python keyword: rosidl refuses it)
float64 r_squared
float64 threshold               # score threshold in force; NaN when none
