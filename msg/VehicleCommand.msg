# The MPCC's input u = [F_xx, delta] for one car.
std_msgs/Header header   # stamp: time the command was computed for
float64 force            # N, rear-wheel longitudinal tyre force F_xx (negative brakes)
float64 steering         # rad, front steering angle delta (positive turns left)
float64 speed            # m/s, planned longitudinal speed one step ahead (for speed-controlled drives)
uint8 status             # 0 = optimal, 1 = fallback (solver failed or overran), 2 = safe stop
uint8 STATUS_OK = 0
uint8 STATUS_FALLBACK = 1
uint8 STATUS_SAFE_STOP = 2
