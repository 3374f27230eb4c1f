# A predicted (or planned) trajectory of one car over N steps: steps 1..N after header.stamp.
# A predictor publishes the opponent's distribution; an MPCC publishes its open-loop plan
# with all covariances zero.
std_msgs/Header header   # stamp: time of the state the prediction starts from (step 0)
string car_id            # the car whose trajectory it is (the predicted opponent; a plan's: the planning
                         # car); empty: one opponent, or recorded before this field existed
string predictor         # predictor name ("kmdkl", "dkl", "gpr", "dnn", "cav", "nmpc", "mpcc"...);
                         # a fallback is named "<configured>->cav"
float64 dt               # s, time between steps

# Per-step mean, N entries each
float64[] s              # m, progress along the centreline, wrapped to [0, lap length)
float64[] e_lat          # m, lateral offset (positive to the left)
float64[] e_psi          # rad, heading relative to the centreline tangent
float64[] v_lon          # m/s, longitudinal velocity
float64[] x              # m, map-frame position
float64[] y              # m
float64[] psi            # rad, map-frame heading

# Per-step uncertainty
float64[] xy_covariance  # m^2, N row-major 2x2 blocks of the (x, y) covariance (4 N entries)
float64[] s_variance     # m^2, variance of s per step
float64[] e_lat_variance # m^2, variance of e_lat per step

float64 computation_time # s, wall time spent producing this prediction

# Calibration (kmdkl_racing.prediction.calibration). Messages recorded before these fields
# existed read as not calibrated.
string calibration           # "online", "offline" or "none"; empty: not recalibrated (and plans)
float64[] covariance_scale   # per step: the factor the predictor's own covariances were multiplied
                             # by to give those above (ellipse axes grow by its square root):
                             # their 2-sigma ellipses are the calibrated 86 % sets;
                             # empty: not recalibrated
float64[] one_sigma_scale    # per step: the calibrated 39 % set is the 1-sigma ellipse of the
                             # covariances above with the variance times this (at most 4);
                             # empty: 1 (not recalibrated, or recorded before this field)
float64 ood_score            # [0, 1]: how far the OV's recent positions lie from what the model's
                             # validation data would have them; -1: not scored
bool out_of_distribution     # the OOD flag (raised and cleared with hysteresis)

# The trained model that made it (kmdkl_racing.prediction.cards.model_id: "<kind>-<12 hex digits of
# its weights' SHA-256>"), so a hot swap (predictor_node's model_dir) shows in every message.
# Empty: a predictor without a model file, a CAV stand-in, or recorded before this field existed.
string model_id
