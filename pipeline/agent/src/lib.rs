//! Closed-loop execution, the pre-programmed baseline and the evaluation experiments.
