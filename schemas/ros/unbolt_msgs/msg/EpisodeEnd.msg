# Closes one demonstration episode.
builtin_interfaces/Time stamp
string episode_id
# The primitives' initials in order, e.g. AMID.
string sequence_type
# The number of primitives executed.
uint32 num_actions
# The last symbolic state reached (s0, s1 or s2).
string final_symbol
