# A symbolic observation: s0 (coarse bolt position known), s1 (socket fitted over the
# bolt head), s2 (bolt removed).
builtin_interfaces/Time stamp
string episode_id
# The step whose observation this is (0 for the initial s0).
uint32 step
# One of: s0, s1, s2.
string symbol
