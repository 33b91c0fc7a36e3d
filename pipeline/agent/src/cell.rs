//! What the agent may touch of the cell it acts in: run a primitive and see what
//! follows (a camera image, or the socket's reading). The cell's ground truth is not
//! part of it: the evaluator reads that from the simulator apart, for the metrics only,
//! so no decision of the agent can depend on it.

use unbolt_schemas::Primitive;
use unbolt_sim::{Observation, Simulator};

/// A cell the agent acts in.
pub trait Cell {
    /// Runs `primitive` and returns what the cell shows after it.
    fn apply(&mut self, primitive: Primitive) -> Observation;
}

/// The simulator as the agent sees it: its observations and nothing else.
pub struct SimulatedCell<'a> {
    sim: &'a mut Simulator,
}

impl<'a> SimulatedCell<'a> {
    /// The simulator `sim`, seen as a cell.
    pub fn new(sim: &'a mut Simulator) -> Self {
        Self { sim }
    }
}

impl Cell for SimulatedCell<'_> {
    fn apply(&mut self, primitive: Primitive) -> Observation {
        self.sim.apply(primitive)
    }
}
