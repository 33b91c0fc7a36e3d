//! State discovery by distinguishable classes: the rule that finds the states the
//! incorrect-sequence count cannot see (docs/design.md §4).
//!
//! An image's *class* is what the demonstrator did after it (its action suffix: PMID,
//! MID, ID, …), read from the demonstrations, never from the ground truth. Classes are
//! the finest partition the demonstrations offer: two images of one class were in the
//! same situation as far as the expert's behaviour shows. Some classes differ only by a
//! chance outcome (MID and MMID: the first Mate failed; PID and PPID: the first Push
//! pushed only partly), and the image cannot tell them apart; others differ by the
//! state (PID and PMID: aligned or not behind the obstacle), and the image can.
//!
//! So: start with every class that has enough images as its own group; repeatedly
//! merge the two groups that a linear classifier ([`crate::lda`]) tells apart worst on
//! held-out demonstrations, while that balanced accuracy is under
//! `distinguishable`. The groups left are the states; an LDA fitted on their images,
//! with a temperature fitted on held-out likelihood, is their grounding (PSG).

use std::collections::{BTreeMap, HashMap};
use unbolt_schemas::{Valid, params};

use ndarray::{Array2, Axis};
use serde::{Deserialize, Serialize};

use crate::SymbolsError;
use crate::gmm::GmmModel;
use crate::lda::{
    balanced_accuracy, episode_folds, fit_lda, fit_temperature, heldout_log_joints, mean_nll,
    predictions,
};

params! {
    /// The `[cluster.discovery]` config values.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct DiscoveryParams in "cluster.discovery" {
        /// Classes with fewer images take no part in the merging; their images get the state the
        /// grounding gives them.
        pub min_class_images: usize = 12; valid: Valid::AtLeast(2.0),
        /// Two groups of classes stay apart when a classifier tells them apart on held-out
        /// demonstrations with at least this balanced accuracy (0.5 is chance).
        pub distinguishable: f64 = 0.65; valid: Valid::Between(0.5, 1.0),
        /// Folds of the held-out tests (demonstrations are never split).
        pub folds: usize = 5; valid: Valid::AtLeast(2.0),
    }
}

impl DiscoveryParams {
    /// Validates the values.
    pub fn check(&self) -> Result<(), SymbolsError> {
        Ok(self.check_declared()?)
    }
}

/// One merge of the discovery: two groups of classes and how well they were told apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Merge {
    /// The classes of one group.
    pub a: Vec<String>,
    /// The classes of the other.
    pub b: Vec<String>,
    /// Held-out balanced accuracy of telling them apart.
    pub balanced_accuracy: f64,
}

/// What the discovery found: the states and how they were told apart, and their
/// grounding.
#[derive(Debug, Clone, PartialEq)]
pub struct Discovery {
    /// The states and the evidence for them.
    pub report: DiscoveryReport,
    /// The grounding: one Gaussian per state, tied covariance, fitted temperature.
    pub gmm: GmmModel,
}

/// The states the discovery found and the evidence for them (what the GMM file and the
/// stage summary record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscoveryReport {
    /// The classes of each state (state i = `states[i]`).
    pub states: Vec<Vec<String>>,
    /// The merges, in order.
    pub merges: Vec<Merge>,
    /// The lowest held-out balanced accuracy between two of the final states (1 when
    /// there is only one).
    pub min_separation: f64,
    /// Classes too small to take part, with their image counts.
    pub small_classes: BTreeMap<String, usize>,
    /// The temperature of the grounding, fitted on held-out likelihood.
    pub temperature: f64,
    /// How the grounding does on held-out demonstrations (None: one state, or too few
    /// demonstrations to hold any out; the temperature is then 1).
    pub heldout: Option<Heldout>,
}

/// The grounding on held-out demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Heldout {
    /// NLL (nats per image) of the states at temperature 1 and at the fitted one.
    pub nll: [f64; 2],
    /// Share of images grounded in their class's state.
    pub accuracy: f64,
}

impl DiscoveryReport {
    /// The closest pair's separation for each number of groups the merging went
    /// through, the last one kept (the curve `clusters/sweep.png` draws).
    pub fn curve(&self) -> Vec<(usize, f64)> {
        let k = self.states.len();
        let mut points: Vec<(usize, f64)> = self
            .merges
            .iter()
            .enumerate()
            .map(|(i, m)| (k + self.merges.len() - i, m.balanced_accuracy))
            .collect();
        if k > 1 {
            points.push((k, self.min_separation));
        }
        points
    }
}

/// The points of `class_of` grouped: the class index of each point (None below the size
/// threshold) and the names of the classes that take part.
struct ClassIndex {
    names: Vec<String>,
    of_point: Vec<Option<usize>>,
    small: BTreeMap<String, usize>,
}

fn index_classes(class_of: &[String], min_images: usize) -> ClassIndex {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for c in class_of {
        *counts.entry(c).or_default() += 1;
    }
    let (big, small): (Vec<_>, Vec<_>) = counts.into_iter().partition(|(_, n)| *n >= min_images);
    let names: Vec<String> = big.iter().map(|(c, _)| (*c).to_owned()).collect();
    let index: HashMap<&str, usize> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    ClassIndex {
        of_point: class_of
            .iter()
            .map(|c| index.get(c.as_str()).copied())
            .collect(),
        small: small.into_iter().map(|(c, n)| (c.to_owned(), n)).collect(),
        names,
    }
}

/// The held-out tests of the discovery, over one set of points.
struct Tester<'a> {
    points: &'a Array2<f64>,
    folds: Vec<usize>,
    classes: &'a ClassIndex,
    cache: HashMap<(Vec<usize>, Vec<usize>), f64>,
}

impl Tester<'_> {
    /// Held-out balanced accuracy of telling the classes `a` from the classes `b`.
    fn separation(&mut self, a: &[usize], b: &[usize]) -> Result<f64, SymbolsError> {
        let key = (a.to_vec(), b.to_vec());
        if let Some(v) = self.cache.get(&key) {
            return Ok(*v);
        }
        let (rows, labels): (Vec<usize>, Vec<usize>) = self
            .classes
            .of_point
            .iter()
            .enumerate()
            .filter_map(|(i, c)| {
                let c = (*c)?;
                a.contains(&c)
                    .then_some((i, 0))
                    .or(b.contains(&c).then_some((i, 1)))
            })
            .unzip();
        let points = self.points.select(Axis(0), &rows);
        let folds: Vec<usize> = rows.iter().map(|&i| self.folds[i]).collect();
        // A group whose images sit in too few demonstrations to hold any out is not
        // shown to differ: chance.
        let value = match heldout_log_joints(&points, &labels, 2, &folds)? {
            Some(lj) => balanced_accuracy(&labels, &predictions(&lj), 2),
            None => 0.5,
        };
        self.cache.insert(key, value);
        Ok(value)
    }

    /// The least separated pair of groups (i < j) and their separation.
    fn closest(
        &mut self,
        groups: &[Vec<usize>],
    ) -> Result<Option<(usize, usize, f64)>, SymbolsError> {
        let mut best: Option<(usize, usize, f64)> = None;
        for i in 0..groups.len() {
            for j in i + 1..groups.len() {
                let s = self.separation(&groups[i], &groups[j])?;
                if best.is_none_or(|(_, _, b)| s < b) {
                    best = Some((i, j, s));
                }
            }
        }
        Ok(best)
    }
}

/// Finds the states of `points` (one row per image) from the class of every image
/// (`class_of`) and its demonstration (`episode_of`, for the folds).
pub fn discover(
    points: &Array2<f64>,
    episode_of: &[usize],
    class_of: &[String],
    params: &DiscoveryParams,
) -> Result<Discovery, SymbolsError> {
    params.check()?;
    let classes = index_classes(class_of, params.min_class_images);
    if classes.names.is_empty() {
        let mut sizes: HashMap<&str, usize> = HashMap::new();
        for c in class_of {
            *sizes.entry(c.as_str()).or_default() += 1;
        }
        return Err(SymbolsError::TooFewClassImages {
            points: points.nrows(),
            classes: sizes.len(),
            largest: sizes.values().copied().max().unwrap_or(0),
            min_class_images: params.min_class_images,
        });
    }
    let mut tester = Tester {
        points,
        folds: episode_folds(episode_of, params.folds),
        classes: &classes,
        cache: HashMap::new(),
    };
    let mut groups: Vec<Vec<usize>> = (0..classes.names.len()).map(|c| vec![c]).collect();
    let names =
        |g: &[usize]| -> Vec<String> { g.iter().map(|&c| classes.names[c].clone()).collect() };
    let mut merges = Vec::new();
    let mut min_separation = 1.0;
    while let Some((i, j, s)) = tester.closest(&groups)? {
        if s >= params.distinguishable {
            min_separation = s;
            break;
        }
        merges.push(Merge {
            a: names(&groups[i]),
            b: names(&groups[j]),
            balanced_accuracy: s,
        });
        let absorbed = groups.remove(j);
        groups[i].extend(absorbed);
        groups[i].sort_unstable();
    }
    let folds = tester.folds;
    ground_states(points, &classes, &groups, &folds).map(|g| Discovery {
        report: DiscoveryReport {
            states: groups.iter().map(|g| names(g)).collect(),
            merges,
            min_separation,
            small_classes: classes.small.clone(),
            temperature: g.temperature,
            heldout: g.heldout,
        },
        gmm: g.gmm,
    })
}

/// The grounding of the found states and its held-out quality.
struct Grounding {
    gmm: GmmModel,
    temperature: f64,
    heldout: Option<Heldout>,
}

/// Fits the states' LDA on the images of the classes that took part, and its
/// temperature on held-out log-likelihoods.
fn ground_states(
    points: &Array2<f64>,
    classes: &ClassIndex,
    groups: &[Vec<usize>],
    folds: &[usize],
) -> Result<Grounding, SymbolsError> {
    let mut state_of_class = vec![0; classes.names.len()];
    for (s, g) in groups.iter().enumerate() {
        for &c in g {
            state_of_class[c] = s;
        }
    }
    let (rows, labels): (Vec<usize>, Vec<usize>) = classes
        .of_point
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (i, state_of_class[c])))
        .unzip();
    let k = groups.len();
    let labelled = points.select(Axis(0), &rows);
    let held_folds: Vec<usize> = rows.iter().map(|&i| folds[i]).collect();
    let lda = fit_lda(&labelled, &labels, k)?;
    let held = if k == 1 {
        None
    } else {
        heldout_log_joints(&labelled, &labels, k, &held_folds)?
    };
    let (temperature, heldout) = match held {
        Some(lj) => {
            let t = fit_temperature(&lj, &labels);
            let hits = predictions(&lj)
                .iter()
                .zip(&labels)
                .filter(|(p, l)| p == l)
                .count();
            let heldout = Heldout {
                nll: [mean_nll(&lj, &labels, 1.0), mean_nll(&lj, &labels, t)],
                accuracy: hits as f64 / labels.len() as f64,
            };
            (t, Some(heldout))
        }
        None => (1.0, None),
    };
    Ok(Grounding {
        gmm: lda.to_gmm(temperature),
        temperature,
        heldout,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gmm::Psg;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Images of four true states in 6 dimensions (state s at 4·e_s), with classes as a
    /// demonstrator would produce them: state 0 "ID", state 1 "MID" or (a failed Mate)
    /// "MMID", state 2 "PID" or "PPID", state 3 "PMID". Returns points, demonstration,
    /// class and true state.
    fn demo_like(n: usize) -> (Array2<f64>, Vec<usize>, Vec<String>, Vec<usize>) {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let mut truth = Vec::new();
        let mut class = Vec::new();
        for i in 0..n {
            let s = i % 4;
            let retry = (i / 4) % 3 == 0;
            truth.push(s);
            class.push(
                match (s, retry) {
                    (0, _) => "ID",
                    (1, false) => "MID",
                    (1, true) => "MMID",
                    (2, false) => "PID",
                    (2, true) => "PPID",
                    _ => "PMID",
                }
                .to_owned(),
            );
        }
        let points = Array2::from_shape_fn((n, 6), |(i, j)| {
            normal.sample(&mut rng) + if j == truth[i] { 4.0 } else { 0.0 }
        });
        let episodes = (0..n).map(|i| i / 3).collect();
        (points, episodes, class, truth)
    }

    #[test]
    fn chance_differences_merge_and_state_differences_stay() {
        let (points, episodes, class, truth) = demo_like(480);
        let Discovery { report: d, gmm } =
            discover(&points, &episodes, &class, &DiscoveryParams::default()).unwrap();
        assert_eq!(
            d.states,
            [
                vec!["ID".to_owned()],
                vec!["MID".into(), "MMID".into()],
                vec!["PID".into(), "PPID".into()],
                vec!["PMID".into()],
            ],
            "{:?}",
            d.merges
        );
        assert_eq!(d.merges.len(), 2);
        assert!(d.merges.iter().all(|m| m.balanced_accuracy < 0.65));
        assert!(d.min_separation > 0.9, "{}", d.min_separation);
        // Six classes, two merges: the curve runs from 6 groups down to the 4 kept.
        let curve: Vec<usize> = d.curve().iter().map(|p| p.0).collect();
        assert_eq!(curve, [6, 5, 4]);
        // The grounding puts (nearly) every image in its true state.
        let psg = Psg::new(&gmm).unwrap();
        let hits = (0..points.nrows())
            .filter(|&i| {
                crate::gmm::argmax(psg.posterior(points.row(i)).unwrap().view()) == truth[i]
            })
            .count();
        assert!(hits as f64 / points.nrows() as f64 > 0.97, "{hits}");
        let heldout = d.heldout.unwrap();
        // The temperature reported is the one the grounding's mixture divides by.
        assert_eq!(gmm.temperature, d.temperature);
        assert!(
            heldout.nll[1] <= heldout.nll[0] + 1e-12,
            "{:?}",
            heldout.nll
        );
    }

    #[test]
    fn small_classes_stay_out_and_params_are_checked() {
        let (points, episodes, mut class, _) = demo_like(200);
        class[0] = "PPPPMID".into();
        let d = discover(&points, &episodes, &class, &DiscoveryParams::default())
            .unwrap()
            .report;
        assert_eq!(d.small_classes.get("PPPPMID"), Some(&1));
        let p = DiscoveryParams {
            distinguishable: 0.2,
            ..DiscoveryParams::default()
        };
        assert!(matches!(
            discover(&points, &episodes, &class, &p),
            Err(SymbolsError::Param {
                name: "cluster.discovery.distinguishable",
                ..
            })
        ));
    }

    #[test]
    fn a_dataset_too_small_to_discover_says_which_minimum_stops_it() {
        // 16 images in four classes of 4: none reaches the default minimum of 12.
        let (points, episodes, _, _) = demo_like(16);
        let class: Vec<String> = (0..16)
            .map(|i| ["ID", "MID", "PID", "PMID"][i % 4].into())
            .collect();
        let err = discover(&points, &episodes, &class, &DiscoveryParams::default()).unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(
                err,
                SymbolsError::TooFewClassImages {
                    points: 16,
                    classes: 4,
                    largest: 4,
                    min_class_images: 12,
                }
            ),
            "{text}"
        );
        assert!(
            text.contains("cluster.discovery.min_class_images"),
            "{text}"
        );
    }
}
