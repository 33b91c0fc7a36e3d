//! What the policy imitates, read from the demonstrations: for every camera image, the
//! primitive that led to it and the expert's next primitive; and, for the observations
//! that are no image (s0 before the first primitive, a symbol reading), the primitive the
//! demonstrations take after them most often.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use unbolt_schemas::{Primitive, StepRow, Symbol};

/// One training example: the image (by id), the primitive that led to it, and the
/// expert's next primitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Example {
    /// The image.
    pub image_id: u64,
    /// The primitive just run (None for an image at step 0).
    pub previous: Option<Primitive>,
    /// What the expert did next.
    pub next: Primitive,
}

/// What the demonstrations do after an observation that is no image.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SymbolRules {
    /// After each symbol read (s0 at the start, s1 before Disassemble …): the primitive
    /// the demonstrations took next most often; a symbol they never continued from is
    /// absent (the episode stops there).
    pub after_symbol: BTreeMap<Symbol, Primitive>,
}

/// The examples and the symbol rules of `steps` (any order): each episode's steps in
/// order, an image step followed by another step gives an example.
pub fn examples(steps: &[StepRow]) -> (Vec<(String, Example)>, SymbolRules) {
    let mut by_episode: BTreeMap<&str, Vec<&StepRow>> = BTreeMap::new();
    for s in steps {
        by_episode.entry(&s.episode_id).or_default().push(s);
    }
    let mut out = Vec::new();
    let mut counts: BTreeMap<Symbol, BTreeMap<Primitive, usize>> = BTreeMap::new();
    for (episode, mut rows) in by_episode {
        rows.sort_by_key(|r| r.step);
        for pair in rows.windows(2) {
            let (now, after) = (pair[0], pair[1]);
            let Some(next) = after.action else { continue };
            match (now.image_id, now.symbol) {
                (Some(image_id), _) => out.push((
                    episode.to_owned(),
                    Example {
                        image_id,
                        previous: now.action,
                        next,
                    },
                )),
                (None, Some(symbol)) => {
                    *counts.entry(symbol).or_default().entry(next).or_default() += 1;
                }
                (None, None) => {}
            }
        }
    }
    let after_symbol = counts
        .into_iter()
        .filter_map(|(s, c)| {
            // The most frequent; ties go to the primitive declared first.
            let best = Primitive::ALL
                .iter()
                .copied()
                .max_by_key(|p| (c.get(p).copied().unwrap_or(0), std::cmp::Reverse(*p as u8)))?;
            (c.get(&best).copied().unwrap_or(0) > 0).then_some((s, best))
        })
        .collect();
    (out, SymbolRules { after_symbol })
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_schemas::ObservationKind;

    fn step(episode: &str, step: u32, action: Option<Primitive>, image: Option<u64>) -> StepRow {
        StepRow {
            episode_id: episode.into(),
            step,
            action,
            observation: if image.is_some() {
                ObservationKind::Image
            } else {
                ObservationKind::Symbol
            },
            symbol: if image.is_some() {
                None
            } else if step == 0 {
                Some(Symbol::S0)
            } else {
                Some(Symbol::S1)
            },
            image_id: image,
            log_time_ns: 0,
        }
    }

    #[test]
    fn each_image_followed_by_a_primitive_is_an_example() {
        use Primitive::*;
        // AMI and APPI, given out of order.
        let steps = vec![
            step("b", 2, Some(Push), Some(21)),
            step("a", 0, None, None),
            step("a", 1, Some(Approach), Some(10)),
            step("a", 2, Some(Mate), Some(11)),
            step("a", 3, Some(Insert), None),
            step("b", 0, None, None),
            step("b", 1, Some(Approach), Some(20)),
            step("b", 3, Some(Push), Some(22)),
            step("b", 4, Some(Insert), None),
        ];
        let (ex, rules) = examples(&steps);
        let got: Vec<(&str, u64, Option<Primitive>, Primitive)> = ex
            .iter()
            .map(|(e, x)| (e.as_str(), x.image_id, x.previous, x.next))
            .collect();
        assert_eq!(
            got,
            [
                ("a", 10, Some(Approach), Mate),
                ("a", 11, Some(Mate), Insert),
                ("b", 20, Some(Approach), Push),
                ("b", 21, Some(Push), Push),
                ("b", 22, Some(Push), Insert),
            ]
        );
        // Every demonstration begins with Approach from s0; none continues after s1.
        assert_eq!(rules.after_symbol, BTreeMap::from([(Symbol::S0, Approach)]));
    }
}
