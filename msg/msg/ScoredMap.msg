# The scored prior map and the score model in force.
std_msgs/Header header
ScoredLandmark[] landmarks
uint32 session_count
string[] predictor_names
float64[] coefficients          # on standardised predictors, order of predictor_names
float64 intercept
float64 elastic_net_alpha       # L1 weight in force (glmnet's alpha)
float64 elastic_net_lambda      # penalty in force ('lambda' is a Python keyword: rosidl refuses it)
float64 r_squared
float64 threshold               # score threshold in force; NaN when none
