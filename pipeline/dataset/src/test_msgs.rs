//! Messages of an episode, made by hand for tests of the reader and the assembler.

use unbolt_schemas::{
    ActionPrimitiveMsg, EpisodeEndMsg, EpisodeStartMsg, HeaderMsg, ImageMsg, SymbolicReadingMsg,
    TimeMsg,
};

/// The start of `id`, a robot episode (no seed, type or σ of the simulator's).
pub(crate) fn start(id: &str) -> EpisodeStartMsg {
    EpisodeStartMsg {
        stamp: TimeMsg::default(),
        episode_id: id.into(),
        scenario: "robot".into(),
        seed: 0,
        episode_index: 0,
        sigma_mm: 0.0,
        requested_type: String::new(),
    }
}

/// `symbol` read at `step` of `id`.
pub(crate) fn symbol(id: &str, step: u32, symbol: &str) -> SymbolicReadingMsg {
    let (stamp, episode_id, symbol) = (TimeMsg::default(), id.into(), symbol.into());
    SymbolicReadingMsg {
        stamp,
        episode_id,
        step,
        symbol,
    }
}

/// `primitive` taken at `step` of `id`.
pub(crate) fn action(id: &str, step: u32, primitive: &str) -> ActionPrimitiveMsg {
    let (stamp, episode_id, primitive) = (TimeMsg::default(), id.into(), primitive.into());
    ActionPrimitiveMsg {
        stamp,
        episode_id,
        step,
        primitive,
    }
}

/// An uncompressed camera image.
pub(crate) fn image(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>) -> ImageMsg {
    ImageMsg {
        header: HeaderMsg::default(),
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step,
        data,
    }
}

/// The end of `id`, saying its sequence type (empty: not said).
pub(crate) fn end(id: &str, sequence_type: &str) -> EpisodeEndMsg {
    EpisodeEndMsg {
        stamp: TimeMsg::default(),
        episode_id: id.into(),
        sequence_type: sequence_type.into(),
        num_actions: sequence_type.len() as u32,
        final_symbol: "s2".into(),
    }
}
