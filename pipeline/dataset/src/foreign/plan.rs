//! Episodes planned from a foreign bag's index: their primitives from the labels table
//! or the action topic, and per primitive its observation — the symbol it ended in, or
//! the first camera image at or after its end, within the tolerance, before the next
//! primitive's end, each image once. Step 0 is the initial reading s0.

use std::collections::HashMap;

use unbolt_schemas::{ObservationKind, Primitive, StepRow, Symbol};

use super::{Ended, ForeignBag, Index, Mark, Plan};
use crate::DatasetError;
use crate::source::{SourceKind, Word};

impl ForeignBag<'_> {
    /// The episodes' primitives, in time order, from the labels or the action topic.
    pub(super) fn episodes(
        &self,
        index: &Index,
    ) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        match self.source.kind {
            SourceKind::Labels => self.episodes_from_labels(index),
            _ => self.episodes_from_marks(index),
        }
    }

    fn episodes_from_labels(
        &self,
        index: &Index,
    ) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        let (first, last) = (index.first_ns.unwrap_or(0), index.last_ns.unwrap_or(0));
        let labels_path = std::path::Path::new(&self.source.labels);
        let mut order: Vec<String> = Vec::new();
        let mut by_episode: HashMap<String, Vec<Ended>> = HashMap::new();
        for r in &self.labels {
            let bad = |problem: String| DatasetError::File {
                path: labels_path.to_path_buf(),
                problem: format!("row {} ({} / {}): {problem}", r.row, r.bag, r.episode),
            };
            // The end must lie in the bag (the image that follows it is there); the
            // start may come before its first message.
            if r.end_time_ns < first || r.end_time_ns > last {
                return Err(bad(format!(
                    "its end {} ns is outside the bag's time range {first} … {last} ns",
                    r.end_time_ns
                )));
            }
            let primitive = match self.source.word(&r.primitive) {
                Some(Word::Primitive(p)) => p,
                _ => {
                    return Err(bad(format!(
                        "`{}` names no primitive (map it in [ingest.source.names])",
                        r.primitive
                    )));
                }
            };
            let symbol = match r.symbol.as_deref().map(|s| self.source.word(s)) {
                None => None,
                Some(Some(Word::Symbol(s))) => Some(s),
                Some(_) => {
                    return Err(bad(format!(
                        "symbol `{}` is not one of s0, s1, s2",
                        r.symbol.as_deref().unwrap_or("")
                    )));
                }
            };
            let id = format!("{}/{}", self.bag.name, r.episode);
            if !by_episode.contains_key(&id) {
                order.push(id.clone());
            }
            by_episode.entry(id).or_default().push(Ended {
                primitive,
                end_ns: r.end_time_ns,
                symbol,
                origin: format!("labels row {}", r.row),
            });
        }
        Ok(order
            .into_iter()
            .map(|id| {
                let mut prims = by_episode.remove(&id).unwrap_or_default();
                prims.sort_by_key(|p| p.end_ns);
                (id, prims)
            })
            .collect())
    }

    fn episodes_from_marks(
        &self,
        index: &Index,
    ) -> Result<Vec<(String, Vec<Ended>)>, DatasetError> {
        let per_bag = self.source.episode_start_topic.is_empty();
        let mut episodes: Vec<Vec<Ended>> = Vec::new();
        let mut open: Option<Vec<Ended>> = per_bag.then(Vec::new);
        for (t, mark) in &index.marks {
            match mark {
                Mark::Start => {
                    if let Some(prev) = open.replace(Vec::new()) {
                        episodes.push(prev);
                        tracing::warn!(
                            "ingest: {}: an episode starts at {t} ns before the previous one ended; the previous one ends there",
                            self.bag.path.display()
                        );
                    }
                }
                Mark::End => episodes.extend(open.take()),
                Mark::Word { word, origin } => {
                    let Some(current) = open.as_mut() else {
                        return Err(self.bad(format!("{origin} comes outside any episode")));
                    };
                    match *word {
                        Word::Primitive(primitive) => current.push(Ended {
                            primitive,
                            end_ns: *t,
                            symbol: None,
                            origin: origin.clone(),
                        }),
                        Word::Symbol(symbol) => match current.last_mut() {
                            Some(last) if last.symbol.is_none() => last.symbol = Some(symbol),
                            _ => {
                                return Err(self.bad(format!(
                                    "{origin}: symbol {} follows no primitive",
                                    symbol.name()
                                )));
                            }
                        },
                    }
                }
            }
        }
        if let Some(last) = open {
            if per_bag {
                episodes.push(last);
            } else {
                return Err(self
                    .bad("the bag ends inside an episode (no message on the episode end topic)"));
            }
        }
        let one = episodes.len() == 1 && per_bag;
        Ok(episodes
            .into_iter()
            .enumerate()
            .map(|(i, prims)| {
                let id = if one {
                    self.bag.name.clone()
                } else {
                    format!("{}/e{i:03}", self.bag.name)
                };
                (id, prims)
            })
            .collect())
    }

    /// Steps of one episode, and the camera message each image step takes.
    pub(super) fn plan(&self, index: &Index, id: &str, prims: &[Ended]) -> Result<Plan, String> {
        let Some(first) = prims.first() else {
            return Err("the episode has no primitives".into());
        };
        let start_ns = first.end_ns;
        let step_row = |step: u32,
                        action: Option<Primitive>,
                        symbol: Option<Symbol>,
                        image_id: Option<u64>,
                        t: i64| StepRow {
            episode_id: id.to_owned(),
            step,
            action,
            observation: if symbol.is_some() {
                ObservationKind::Symbol
            } else {
                ObservationKind::Image
            },
            symbol,
            image_id,
            log_time_ns: t,
        };
        let mut steps = vec![step_row(0, None, Some(Symbol::S0), None, start_ns)];
        let mut frames = Vec::new();
        let tolerance = self.source.tolerance_ns();
        let mut taken = 0;
        for (i, p) in prims.iter().enumerate() {
            let step = steps.len() as u32;
            if let Some(symbol) = p.symbol {
                steps.push(step_row(
                    step,
                    Some(p.primitive),
                    Some(symbol),
                    None,
                    p.end_ns,
                ));
                continue;
            }
            // At or after its end, within the tolerance, not after the next primitive's
            // end, and not the image the previous primitive took.
            let until = prims
                .get(i + 1)
                .map_or(p.end_ns.saturating_add(tolerance), |next| {
                    next.end_ns.min(p.end_ns.saturating_add(tolerance))
                });
            let at = index
                .frames
                .partition_point(|f| f.log_time_ns < p.end_ns)
                .max(taken);
            let frame = index
                .frames
                .get(at)
                .filter(|f| f.log_time_ns <= until)
                .ok_or_else(|| {
                    format!(
                        "{} ({}, ends at {} ns): no camera image within {} ms after it",
                        p.origin,
                        p.primitive.name(),
                        p.end_ns,
                        self.source.image_tolerance_ms
                    )
                })?;
            taken = at + 1;
            steps.push(step_row(
                step,
                Some(p.primitive),
                None,
                None,
                frame.log_time_ns,
            ));
            frames.push((step, *frame));
        }
        if frames.is_empty() {
            return Err("the episode has no camera images".into());
        }
        Ok(Plan {
            id: id.to_owned(),
            start_ns,
            steps,
            frames,
        })
    }
}

#[cfg(test)]
mod tests {
    use unbolt_schemas::Topics;

    use super::*;
    use crate::bags::Bag;
    use crate::foreign::Frame;
    use crate::images::ImagePrep;
    use crate::source::SourceParams;

    fn frames(times_ms: &[i64]) -> Index {
        Index {
            frames: times_ms
                .iter()
                .enumerate()
                .map(|(i, t)| Frame {
                    log_time_ns: t * 1_000_000,
                    key: (0, i as u64 + 1),
                    compressed: false,
                })
                .collect(),
            ..Index::default()
        }
    }

    fn ended(primitive: Primitive, end_ms: i64, symbol: Option<Symbol>) -> Ended {
        Ended {
            primitive,
            end_ns: end_ms * 1_000_000,
            symbol,
            origin: format!("test {end_ms}"),
        }
    }

    fn plan_with(index: &Index, prims: &[Ended], tolerance_ms: u64) -> Result<Plan, String> {
        let bag = Bag {
            name: "b".into(),
            path: "b.mcap".into(),
            files: vec![],
            message_compression: None,
        };
        let source = SourceParams {
            kind: SourceKind::Labels,
            image_tolerance_ms: tolerance_ms,
            ..SourceParams::default()
        };
        let topics = Topics::default();
        let reader = ForeignBag {
            bag: &bag,
            ordinal: 0,
            source: &source,
            topics: &topics,
            prep: ImagePrep::default(),
            skip_bad: false,
            labels: vec![],
        };
        reader.plan(index, "b/1", prims)
    }

    #[test]
    fn each_primitive_takes_the_first_image_after_its_end_once() {
        let index = frames(&[90, 105, 110, 300, 320]);
        let prims = [
            ended(Primitive::Approach, 100, None),
            // Ends after the image Approach took (105): takes the next one.
            ended(Primitive::Mate, 107, None),
            ended(Primitive::Insert, 200, Some(Symbol::S1)),
            ended(Primitive::Disassemble, 310, None),
        ];
        let plan = plan_with(&index, &prims, 50).unwrap();
        let taken: Vec<(u32, i64)> = plan
            .frames
            .iter()
            .map(|(step, f)| (*step, f.log_time_ns / 1_000_000))
            .collect();
        assert_eq!(taken, vec![(1, 105), (2, 110), (4, 320)]);
        assert_eq!(
            plan.steps[0].symbol,
            Some(Symbol::S0),
            "step 0 is the reading s0"
        );
        assert_eq!(plan.steps[3].symbol, Some(Symbol::S1));
        assert_eq!(plan.steps.len(), 5);
    }

    #[test]
    fn no_image_within_the_tolerance_or_before_the_next_end_is_named() {
        let index = frames(&[100, 400]);
        let prims = [ended(Primitive::Approach, 150, None)];
        let err = plan_with(&index, &prims, 200).unwrap_err();
        assert!(
            err.contains("no camera image within 200 ms") && err.contains("test 150"),
            "{err}"
        );
        // The image after Approach comes only after Mate ended: not Approach's.
        let index = frames(&[100, 260, 270]);
        let prims = [
            ended(Primitive::Approach, 150, None),
            ended(Primitive::Mate, 250, None),
        ];
        let err = plan_with(&index, &prims, 500).unwrap_err();
        assert!(
            err.starts_with(
                "test 150 (Approach, ends at 150000000 ns): no camera image within 500 ms"
            ),
            "{err}"
        );
    }
}
