# The simulator's true state after a step. For audit and evaluation only: no learning
# stage reads it.
builtin_interfaces/Time stamp
string episode_id
uint32 step
# True bolt position minus tool position, in the cover plane (millimetres).
float64 bolt_offset_x_mm
float64 bolt_offset_y_mm
# Length of that offset (millimetres).
float64 misalignment_mm
# True when the misalignment is within the Insert tolerance.
bool aligned
# True when an obstacle intrudes into the clearance zone around the bolt.
bool blocked
bool socket_fitted
bool bolt_removed
# The obstacle (wood block), when there is one: centre minus true bolt position
# (millimetres), size (millimetres) and yaw (radians).
bool obstacle_present
float64 obstacle_offset_x_mm
float64 obstacle_offset_y_mm
float64 obstacle_length_mm
float64 obstacle_width_mm
float64 obstacle_yaw_rad
