//! Symbolic states and operators: clustering, PSG, transition matrices, KL and the planner.
