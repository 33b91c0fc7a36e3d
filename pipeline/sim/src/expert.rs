//! The expert demonstrator: a policy that sees the true state (as the paper's
//! expert-controlled robot does) and picks the primitive a skilled operator would.

use unbolt_schemas::Primitive;

use crate::params::SimParams;
use crate::world::World;

/// The expert's next primitive: Approach first, then Push while something blocks, Mate
/// while misaligned, Insert, and Disassemble once the socket is fitted.
pub fn expert_action(world: &World, approached: bool, params: &SimParams) -> Primitive {
    if !approached {
        Primitive::Approach
    } else if world.socket_fitted {
        Primitive::Disassemble
    } else if world.blocked(params.world.clearance_radius_mm) {
        Primitive::Push
    } else if world.misalignment_mm() >= params.primitives.insert_tolerance_mm {
        Primitive::Mate
    } else {
        Primitive::Insert
    }
}
