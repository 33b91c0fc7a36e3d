//! Synthetic demonstration steps: the `dataset/steps` rows a demonstration with the given
//! action letters would have, for tests and benchmarks of relate without a simulator.

use unbolt_schemas::{ObservationKind, Primitive, StepRow, Symbol};

/// The steps of one demonstration whose primitives are `letters` (e.g. "APMID"): the
/// reading s0 at step 0, an image after every primitive but the last two, then s1 after
/// Insert and s2 after Disassemble. Images are numbered from `first_image_id` on; step k
/// is logged at k ns.
///
/// # Panics
/// When a letter names no primitive.
#[allow(clippy::expect_used)]
pub fn demonstration_steps(episode_id: &str, letters: &str, first_image_id: u64) -> Vec<StepRow> {
    let n = letters.len();
    let mut steps = vec![StepRow {
        episode_id: episode_id.into(),
        step: 0,
        action: None,
        observation: ObservationKind::Symbol,
        symbol: Some(Symbol::S0),
        image_id: None,
        log_time_ns: 0,
    }];
    let mut next_image = first_image_id;
    for (i, letter) in letters.chars().enumerate() {
        let image = i + 2 < n;
        steps.push(StepRow {
            episode_id: episode_id.into(),
            step: i as u32 + 1,
            action: Some(Primitive::from_letter(letter).expect("a primitive's letter")),
            observation: if image {
                ObservationKind::Image
            } else {
                ObservationKind::Symbol
            },
            symbol: (!image).then_some(if i + 1 == n { Symbol::S2 } else { Symbol::S1 }),
            image_id: image.then(|| {
                next_image += 1;
                next_image - 1
            }),
            log_time_ns: i as i64 + 1,
        });
    }
    steps
}
