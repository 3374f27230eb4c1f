# Full state of one car, as estimated on that car (or ground truth from the simulator).
std_msgs/Header header  # stamp: time of the state; frame_id: map frame of the Cartesian pose
string car_id           # the car's name ("ego", "opp", "opp2", ...)

# Cartesian state X = [x, y, psi, v_lon, v_lat, w_z] in the map frame
float64 x               # m, rear-to-front axle midpoint (centre of gravity) position
float64 y               # m
float64 psi             # rad, heading in [-pi, pi)
float64 v_lon           # m/s, longitudinal velocity in the body frame
float64 v_lat           # m/s, lateral velocity in the body frame (positive to the left)
float64 w_z             # rad/s, yaw rate (positive counter-clockwise)

# Frenet state relative to the track centreline
float64 s               # m, progress along the centreline in [0, lap length)
float64 e_lat           # m, lateral offset from the centreline (positive to the left)
float64 e_psi           # rad, heading relative to the centreline tangent in [-pi, pi)

uint32 lap              # number of completed laps

# Row-major 6x6 covariance of [x, y, psi, v_lon, v_lat, w_z] (units: products of the above)
float64[36] covariance
