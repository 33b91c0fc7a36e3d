# What the agent believes and plans after a step, published for monitoring.
builtin_interfaces/Time stamp
string episode_id
# The step it follows (1 for the first primitive).
uint32 step
# The primitive just run.
string primitive
# What was observed after it: "image", or the symbolic reading (s1, s2).
string observed
# The symbolic states, in the order of the distributions below.
string[] states
# The filter's prediction from the previous belief and the primitive (empty when the
# belief is the last observation's distribution, execute.belief.mode = "observation").
float64[] prediction
# The observation's likelihood over the states (empty as above).
float64[] likelihood
# The belief planned from.
float64[] posterior
# Its entropy in bits.
float64 entropy_bits
# The image's log density under the operators' mixture, and whether it fell below the
# floor of the images they were learned from (false for a symbolic reading).
float64 log_density
bool unfamiliar
# Whether a new plan was made after this step.
bool replanned
# The plan in force after this step (what remains to run), and the goal probability it
# predicts.
string[] plan
float64 plan_goal_probability
# The primitive the agent runs next; empty when the episode ends here.
string next_primitive
