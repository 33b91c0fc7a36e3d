# One action primitive, logged when the robot starts executing it.
builtin_interfaces/Time stamp
# The episode it belongs to.
string episode_id
# Its position in the episode: 1 for the first primitive (0 is the initial reading s0).
uint32 step
# One of: Approach, Mate, Push, Insert, Disassemble.
string primitive
