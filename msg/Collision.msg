# A contact episode between two simulated cars (sim_node), published when it starts and again
# whenever its classification changes (minor -> major); `id` tells the updates of one episode apart.
std_msgs/Header header    # stamp: when the contact began
uint32 id                 # episode number within the race
string[] cars             # the two cars, e.g. ["ego", "opp"]
string severity           # "minor" (any contact) or "major" (docs/simulator.md, "Collisions")
string[] reasons          # why it is major (empty when minor)
float64 x                 # m, where the contact began (map frame)
float64 y                 # m
float64 max_normal_speed  # m/s, largest closing speed along the contact normal so far
float64 max_depth         # m, largest penetration depth so far
