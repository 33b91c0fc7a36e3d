//! The operators artifact: one human-readable JSON file with the symbolic operators
//! o = (name, primitive, parameter, PSG, STP) of the paper, every matrix, the GMM, the
//! encoder's path and hash and the config (docs/design.md §4). Loading checks it, and the
//! loaded [`Operators`] is the planning API: ground a latent into a distribution over
//! states, and predict S·P^a.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2, ArrayView1};
use serde::{Deserialize, Serialize};
use unbolt_schemas::Primitive;

use crate::SymbolsError;
use crate::gmm::{Familiarity, GmmModel, Psg, softmax_log};
use crate::matrices::{Group, Matrices, StateSpace};

/// The `format` field of an operators file.
pub const OPERATORS_FORMAT: &str = "unbolt.operators";
/// The layout version of an operators file.
pub const OPERATORS_FORMAT_VERSION: u32 = 1;
/// The sensory data every operator's PSG reads (the paper's "parameter").
pub const OPERATOR_PARAMETER: &str = "eye-in-hand RGB image";

/// One symbolic operator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperatorEntry {
    /// The operator's name.
    pub name: String,
    /// The action primitive it executes.
    pub primitive: Primitive,
    /// The sensory data its PSG grounds.
    pub parameter: String,
    /// Where its PSG is in this file.
    pub psg: String,
    /// Where its STP (P^a) is in this file.
    pub stp: String,
}

/// T^a and P^a as nested lists.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionEntry {
    /// T^a (groups × groups).
    #[serde(rename = "T")]
    pub t: Vec<Vec<f64>>,
    /// P^a (states × states).
    #[serde(rename = "P")]
    pub p: Vec<Vec<f64>>,
}

/// The encoder that made the latents.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EncoderRef {
    /// The model directory, relative to the run directory.
    pub path: PathBuf,
    /// BLAKE3 of its weights file.
    pub hash: String,
}

/// The operators file, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorsFile {
    /// Always [`OPERATORS_FORMAT`].
    pub format: String,
    /// Always [`OPERATORS_FORMAT_VERSION`].
    pub format_version: u32,
    /// The number of image clusters.
    pub k: usize,
    /// State names: c0…c{k−1}, s0, s1, s2, ⊥.
    pub states: Vec<String>,
    /// The operators, one per primitive.
    pub operators: Vec<OperatorEntry>,
    /// The groups (sequence type, position), in matrix order.
    pub groups: Vec<Group>,
    /// N_cs (states × groups).
    #[serde(rename = "N_cs")]
    pub n_cs: Vec<Vec<f64>>,
    /// Q (states × groups).
    #[serde(rename = "Q")]
    pub q: Vec<Vec<f64>>,
    /// K (groups × states).
    #[serde(rename = "K")]
    pub k_matrix: Vec<Vec<f64>>,
    /// T^a and P^a per primitive.
    pub actions: BTreeMap<Primitive, ActionEntry>,
    /// The GMM of the PSG.
    pub gmm: GmmModel,
    /// The encoder whose latents the GMM was fitted on.
    pub encoder: EncoderRef,
    /// The resolved config of the stages that made it.
    pub config: serde_json::Value,
}

fn to_rows(m: &Array2<f64>) -> Vec<Vec<f64>> {
    m.rows().into_iter().map(|r| r.to_vec()).collect()
}

impl OperatorsFile {
    /// Assembles the file from the learned parts.
    pub fn new(
        matrices: &Matrices,
        gmm: GmmModel,
        encoder: EncoderRef,
        config: serde_json::Value,
    ) -> Self {
        let operators = Primitive::ALL
            .iter()
            .map(|p| OperatorEntry {
                name: p.name().to_lowercase(),
                primitive: *p,
                parameter: OPERATOR_PARAMETER.into(),
                psg: "gmm".into(),
                stp: format!("actions.{}.P", p.name()),
            })
            .collect();
        Self {
            format: OPERATORS_FORMAT.into(),
            format_version: OPERATORS_FORMAT_VERSION,
            k: matrices.space.k,
            states: matrices.space.names(),
            operators,
            groups: matrices.groups.clone(),
            n_cs: to_rows(&matrices.n_cs),
            q: to_rows(&matrices.q),
            k_matrix: to_rows(&matrices.k),
            actions: matrices
                .actions
                .iter()
                .map(|(a, m)| {
                    (
                        *a,
                        ActionEntry {
                            t: to_rows(&m.t),
                            p: to_rows(&m.p),
                        },
                    )
                })
                .collect(),
            gmm,
            encoder,
            config,
        }
    }
}

/// A latent μ grounded ([`Operators::ground_familiar`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundedLatent {
    /// The PSG on the clusters, zero on s0, s1, s2 and ⊥.
    pub distribution: Array1<f64>,
    /// How familiar μ is next to the images the operators were learned from.
    pub familiarity: Familiarity,
    /// Each cluster's log score at the mixture's temperature, log(w_c·N(μ; μ_c, Σ_c))/T:
    /// the PSG before normalisation.
    pub log_scores: Array1<f64>,
}

/// Loaded and checked operators: the planning API.
#[derive(Debug, Clone)]
pub struct Operators {
    file: OperatorsFile,
    space: StateSpace,
    psg: Psg,
    p: BTreeMap<Primitive, Array2<f64>>,
}

/// Rows of a stored matrix, checked for shape.
fn matrix(rows: &[Vec<f64>], shape: (usize, usize), what: &str) -> Result<Array2<f64>, String> {
    if rows.len() != shape.0 || rows.iter().any(|r| r.len() != shape.1) {
        return Err(format!("{what} is not {} × {}", shape.0, shape.1));
    }
    Ok(Array2::from_shape_fn(shape, |(i, j)| rows[i][j]))
}

impl Operators {
    /// Checks a file's contents: format, shapes, every P^a row a distribution, and a
    /// usable GMM over k components.
    pub fn from_file(file: OperatorsFile) -> Result<Self, String> {
        if file.format != OPERATORS_FORMAT || file.format_version != OPERATORS_FORMAT_VERSION {
            return Err(format!(
                "format {} version {} is not {OPERATORS_FORMAT} version {OPERATORS_FORMAT_VERSION}",
                file.format, file.format_version
            ));
        }
        let space = StateSpace { k: file.k };
        if file.states != space.names() {
            return Err(format!(
                "states {:?} are not those of k = {}",
                file.states, file.k
            ));
        }
        let (s, g) = (space.len(), file.groups.len());
        matrix(&file.n_cs, (s, g), "N_cs")?;
        matrix(&file.q, (s, g), "Q")?;
        matrix(&file.k_matrix, (g, s), "K")?;
        let mut p = BTreeMap::new();
        for primitive in Primitive::ALL {
            let entry = file
                .actions
                .get(&primitive)
                .ok_or_else(|| format!("actions has no {primitive}"))?;
            matrix(&entry.t, (g, g), &format!("actions.{primitive}.T"))?;
            let pa = matrix(&entry.p, (s, s), &format!("actions.{primitive}.P"))?;
            for (i, row) in pa.rows().into_iter().enumerate() {
                let what = format!("row {} of actions.{primitive}.P", file.states[i]);
                if let Some((j, v)) = row
                    .iter()
                    .enumerate()
                    .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
                {
                    return Err(format!(
                        "{what} is not a distribution: its entry for {} is {v}",
                        file.states[j]
                    ));
                }
                if (row.sum() - 1.0).abs() > 1e-6 {
                    return Err(format!(
                        "{what} is not a distribution: it sums to {}",
                        row.sum()
                    ));
                }
            }
            p.insert(primitive, pa);
        }
        let psg = Psg::new(&file.gmm).map_err(|e| format!("gmm: {e}"))?;
        if psg.k() != file.k {
            return Err(format!(
                "the GMM has {} components, not k = {}",
                psg.k(),
                file.k
            ));
        }
        Ok(Self {
            file,
            space,
            psg,
            p,
        })
    }

    /// Reads and checks an operators file.
    pub fn load(path: &Path) -> Result<Self, SymbolsError> {
        let bad = |problem: String| SymbolsError::File {
            path: path.to_path_buf(),
            problem,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let file: OperatorsFile = serde_json::from_slice(&bytes)
            .map_err(|e| bad(format!("not an operators file: {e}")))?;
        Self::from_file(file).map_err(bad)
    }

    /// The stored file.
    pub fn file(&self) -> &OperatorsFile {
        &self.file
    }

    /// The state indices.
    pub fn space(&self) -> StateSpace {
        self.space
    }

    /// The state names.
    pub fn state_names(&self) -> &[String] {
        &self.file.states
    }

    /// The state names as a person reads them: each image state with the demonstrated
    /// classes it gathers (`c2 · PID+PPID`: still needs Push, then Insert), the
    /// symbolic states and ⊥ as they are ([`state_labels`]).
    pub fn display_names(&self) -> Vec<String> {
        state_labels(
            &self.file.states,
            self.file.k,
            &self.file.groups,
            &self.file.n_cs,
        )
    }

    /// The encoder the operators were learned with.
    pub fn encoder(&self) -> &EncoderRef {
        &self.file.encoder
    }

    /// Errors unless `hash` is the hash of the encoder the operators were learned with.
    pub fn check_encoder(&self, hash: &str, encoder_path: &Path) -> Result<(), SymbolsError> {
        if hash != self.file.encoder.hash {
            return Err(SymbolsError::EncoderMismatch {
                encoder: encoder_path.to_path_buf(),
                found: hash.to_owned(),
                expected: self.file.encoder.hash.clone(),
            });
        }
        Ok(())
    }

    /// The GMM posterior over the k clusters of a latent μ.
    pub fn psg(&self, mu: &[f32]) -> Result<Array1<f64>, SymbolsError> {
        let z: Array1<f64> = mu.iter().map(|v| f64::from(*v)).collect();
        self.psg.posterior(z.view())
    }

    /// A latent μ grounded into a distribution over every state (the PSG on the clusters,
    /// zero on s0, s1, s2 and ⊥).
    pub fn ground(&self, mu: &[f32]) -> Result<Array1<f64>, SymbolsError> {
        Ok(self.ground_familiar(mu)?.distribution)
    }

    /// [`Operators::ground`], with how familiar μ is next to the images the operators
    /// were learned from and each cluster's log score (one evaluation of the mixture for
    /// all three).
    pub fn ground_familiar(&self, mu: &[f32]) -> Result<GroundedLatent, SymbolsError> {
        let z: Array1<f64> = mu.iter().map(|v| f64::from(*v)).collect();
        let (log_scores, familiarity) = self.psg.log_scores_and_familiarity(z.view())?;
        Ok(GroundedLatent {
            distribution: self.on_every_state(&softmax_log(&log_scores)),
            familiarity,
            log_scores,
        })
    }

    /// An image grounded together with other views of it (e.g. its mirror images): the
    /// PSG is the mean of the views' PSGs, the log scores are its logarithm (so that
    /// [`Operators::ground_excluding`] renormalises that mean), and the familiarity is
    /// the image's own.
    pub fn ground_views(
        &self,
        image: &[f32],
        others: &[Vec<f32>],
    ) -> Result<GroundedLatent, SymbolsError> {
        let own = self.ground_familiar(image)?;
        let mut mean = softmax_log(&own.log_scores);
        for mu in others {
            let z: Array1<f64> = mu.iter().map(|v| f64::from(*v)).collect();
            mean += &softmax_log(&self.psg.log_scores_and_familiarity(z.view())?.0);
        }
        mean /= (1 + others.len()) as f64;
        Ok(GroundedLatent {
            distribution: self.on_every_state(&mean),
            familiarity: own.familiarity,
            log_scores: mean.mapv(f64::ln),
        })
    }

    /// The PSG with the clusters marked in `excluded` taken out: the posterior over the
    /// others from the log scores (so it is defined where the PSG puts all its mass on
    /// an excluded cluster), as a distribution over every state. None when every
    /// cluster is excluded, no other has a finite score, or the scores are not the
    /// clusters'.
    pub fn ground_excluding(
        &self,
        log_scores: ArrayView1<f64>,
        excluded: &[bool],
    ) -> Option<Array1<f64>> {
        if log_scores.len() != self.space.k || excluded.len() != self.space.k {
            return None;
        }
        let kept = Array1::from_iter(
            log_scores
                .iter()
                .zip(excluded)
                .map(|(s, e)| if *e { f64::NEG_INFINITY } else { *s }),
        );
        if !kept.iter().any(|s| s.is_finite()) {
            return None;
        }
        Some(self.on_every_state(&softmax_log(&kept)))
    }

    /// A distribution over the clusters placed in the whole state space (zero on s0,
    /// s1, s2 and ⊥).
    fn on_every_state(&self, psg: &Array1<f64>) -> Array1<f64> {
        let mut s = Array1::zeros(self.space.len());
        for (c, p) in psg.iter().enumerate() {
            s[c] = *p;
        }
        s
    }

    /// P^a of a primitive.
    pub fn transition(&self, primitive: Primitive) -> &Array2<f64> {
        &self.p[&primitive]
    }

    /// Every primitive with its P^a, in [`Primitive::ALL`] order: what the planner takes.
    pub fn transitions(&self) -> Vec<(Primitive, &Array2<f64>)> {
        self.p.iter().map(|(a, p)| (*a, p)).collect()
    }

    /// S·P^a: the predicted distribution after `primitive` from `s`.
    pub fn predict(&self, s: ArrayView1<f64>, primitive: Primitive) -> Array1<f64> {
        s.dot(self.transition(primitive))
    }
}

/// Most classes named in one state's label; more are shown as "…".
const LABEL_CLASSES: usize = 3;

/// Labels of `states` (the first `k` are image states): an image state is named with
/// the classes (a demonstrated image's remaining sequence, e.g. `PMID` for "Push, Mate,
/// Insert, Disassemble still to do") of which it holds at least half of the images,
/// most images first, or the class it holds most of when it holds no majority. From
/// N_cs (states × groups), each group's class being its sequence type from its
/// position on.
pub fn state_labels(
    states: &[String],
    k: usize,
    groups: &[Group],
    n_cs: &[Vec<f64>],
) -> Vec<String> {
    let mut per_class: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for (g, group) in groups.iter().enumerate() {
        let Some(class) = group.sequence_type.get(group.position..) else {
            continue;
        };
        if class.is_empty() {
            continue;
        }
        let counts = per_class.entry(class).or_insert_with(|| vec![0.0; k]);
        for (state, count) in counts.iter_mut().enumerate() {
            *count += n_cs
                .get(state)
                .and_then(|row| row.get(g))
                .copied()
                .unwrap_or(0.0);
        }
    }
    states
        .iter()
        .enumerate()
        .map(|(state, name)| {
            if state >= k {
                return name.clone();
            }
            let mut held: Vec<(&str, f64, f64)> = per_class
                .iter()
                .map(|(class, counts)| {
                    let total: f64 = counts.iter().sum();
                    let share = if total > 0.0 {
                        counts[state] / total
                    } else {
                        0.0
                    };
                    (*class, counts[state], share)
                })
                .filter(|(_, n, _)| *n > 0.0)
                .collect();
            held.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
            let mut named: Vec<&str> = held
                .iter()
                .filter(|(_, _, share)| *share >= 0.5)
                .map(|(c, _, _)| *c)
                .collect();
            if named.is_empty() {
                named.extend(held.first().map(|(c, _, _)| *c));
            }
            if named.is_empty() {
                return name.clone();
            }
            let more = named.len() > LABEL_CLASSES;
            named.truncate(LABEL_CLASSES);
            format!(
                "{name} · {}{}",
                named.join("+"),
                if more { "+…" } else { "" }
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_are_labelled_by_the_classes_they_hold() {
        let g = |t: &str, p| Group {
            sequence_type: t.into(),
            position: p,
        };
        // Groups: AID@1 (ID), AMID@1 (MID), AMID@2 (ID), APID@1 (PID), APPID@1 (PPID).
        let groups = [
            g("AID", 1),
            g("AMID", 1),
            g("AMID", 2),
            g("APID", 1),
            g("APPID", 1),
        ];
        let n_cs = vec![
            // c0: all ID images (both groups), one MID.
            vec![10.0, 1.0, 8.0, 0.0, 0.0],
            // c1: most MID.
            vec![0.0, 9.0, 0.0, 0.0, 0.0],
            // c2: PID and PPID.
            vec![0.0, 0.0, 0.0, 6.0, 2.0],
        ];
        let states: Vec<String> = ["c0", "c1", "c2", "s0", "⊥"].map(String::from).into();
        let labels = state_labels(&states, 3, &groups, &n_cs);
        assert_eq!(labels, ["c0 · ID", "c1 · MID", "c2 · PID+PPID", "s0", "⊥"]);
        // A state that holds no class's majority is named by the class it holds most of.
        let n_cs = vec![
            vec![10.0, 0.0, 8.0, 6.0, 2.0],
            vec![0.0, 0.0, 0.0, 5.0, 0.0],
        ];
        let labels = state_labels(&states[..2], 2, &groups, &n_cs);
        assert_eq!(labels, ["c0 · ID+PID+PPID", "c1 · PID"]);
    }
    use crate::gmm::{GmmParams, fit_gmm};
    use crate::matrices::{DemoStep, Observed, build_matrices};
    use unbolt_schemas::Symbol;

    fn sample() -> OperatorsFile {
        let step = |a: Option<Primitive>, o| DemoStep {
            action: a,
            observed: o,
        };
        let demos = vec![
            vec![
                step(None, Observed::Symbol(Symbol::S0)),
                step(Some(Primitive::Approach), Observed::Image(1)),
                step(Some(Primitive::Insert), Observed::Symbol(Symbol::S1)),
            ],
            vec![
                step(None, Observed::Symbol(Symbol::S0)),
                step(Some(Primitive::Approach), Observed::Image(0)),
                step(Some(Primitive::Mate), Observed::Image(1)),
                step(Some(Primitive::Insert), Observed::Symbol(Symbol::S1)),
            ],
        ];
        let m = build_matrices(2, &demos).unwrap();
        let points = Array2::from_shape_fn((40, 2), |(i, j)| {
            (i % 2) as f64 * 5.0 + ((i * 7 + j * 3) % 11) as f64 * 0.1
        });
        let gmm = fit_gmm(&points, 2, &GmmParams::default(), 0).unwrap();
        OperatorsFile::new(
            &m,
            gmm,
            EncoderRef {
                path: "model".into(),
                hash: "abc".into(),
            },
            serde_json::json!({}),
        )
    }

    #[test]
    fn save_load_ground_predict() {
        let file = sample();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("operators.json");
        std::fs::write(&path, serde_json::to_vec_pretty(&file).unwrap()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json["k"], 2);
        assert!(json["actions"]["Mate"]["P"].is_array());
        assert!(json["actions"]["Insert"]["T"].is_array());
        let ops = Operators::load(&path).unwrap();
        assert_eq!(ops.file(), &file, "the file reads back as it was written");
        let mu = [5.2f32, 5.3];
        let s = ops.ground(&mu).unwrap();
        assert_eq!(s.len(), 6);
        // The clusters carry the PSG; s0, s1, s2 and ⊥ nothing.
        let psg = ops.psg(&mu).unwrap();
        for c in 0..2 {
            assert!((s[c] - psg[c]).abs() < 1e-12, "{s} vs {psg}");
        }
        assert!(s.iter().skip(2).all(|p| *p == 0.0), "{s}");
        // Insert was demonstrated from c1 only (AI@1, AMI@2), always into s1, and never
        // from c0: S·P^Insert moves c1's mass to s1 and c0's to ⊥, whichever the PSG.
        let space = ops.space();
        let after = ops.predict(s.view(), Primitive::Insert);
        assert!(
            (after[space.symbol(Symbol::S1)] - s[1]).abs() < 1e-12,
            "{after}"
        );
        assert!((after[space.bottom()] - s[0]).abs() < 1e-12, "{after}");
        assert!(ops.check_encoder("abc", Path::new("model")).is_ok());
        assert!(matches!(
            ops.check_encoder("other", Path::new("model")),
            Err(SymbolsError::EncoderMismatch { .. })
        ));
    }

    #[test]
    fn grounding_without_a_cluster_is_defined_where_the_psg_underflows() {
        let ops = Operators::from_file(sample()).unwrap();
        // Far beyond the cluster at 5: the PSG puts all of its mass there, the other
        // cluster's share underflows to 0.
        let g = ops.ground_familiar(&[40.0, 40.0]).unwrap();
        let near = crate::argmax(g.distribution.view());
        assert_eq!(g.distribution[near], 1.0);
        assert_eq!(g.distribution[1 - near], 0.0);
        let softmax = softmax_log(&g.log_scores);
        for c in 0..2 {
            assert!((softmax[c] - g.distribution[c]).abs() < 1e-12);
        }
        // Without it, the other cluster takes the whole distribution; symbols stay 0.
        let mut excluded = vec![false; 2];
        excluded[near] = true;
        let other = ops
            .ground_excluding(g.log_scores.view(), &excluded)
            .unwrap();
        assert_eq!(other.len(), 6);
        assert!((other[1 - near] - 1.0).abs() < 1e-12, "{other}");
        assert_eq!(other[near], 0.0);
        assert!(other.iter().skip(2).all(|p| *p == 0.0));
        // Every cluster excluded, or scores of another model: nothing.
        assert!(
            ops.ground_excluding(g.log_scores.view(), &[true, true])
                .is_none()
        );
        assert!(
            ops.ground_excluding(Array1::zeros(3).view(), &[false; 3])
                .is_none()
        );
    }

    #[test]
    fn views_are_grounded_as_the_mean_of_their_psgs() {
        let ops = Operators::from_file(sample()).unwrap();
        let (image, other) = (vec![1.0f32, 1.5], vec![4.0f32, 4.5]);
        let (a, b) = (
            ops.ground_familiar(&image).unwrap(),
            ops.ground_familiar(&other).unwrap(),
        );
        assert!((a.distribution[0] - b.distribution[0]).abs() > 0.1);
        let both = ops
            .ground_views(&image, std::slice::from_ref(&other))
            .unwrap();
        for s in 0..both.distribution.len() {
            let mean = (a.distribution[s] + b.distribution[s]) / 2.0;
            assert!((both.distribution[s] - mean).abs() < 1e-12);
        }
        // The log scores renormalise that mean; the familiarity is the image's own.
        let softmax = softmax_log(&both.log_scores);
        assert!((softmax[0] - both.distribution[0]).abs() < 1e-12);
        assert_eq!(both.familiarity, a.familiarity);
        // No other view: the image's own grounding.
        let alone = ops.ground_views(&image, &[]).unwrap();
        assert_eq!(alone.distribution, a.distribution);
    }

    #[test]
    fn damaged_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("operators.json");
        let mut file = sample();
        file.actions.get_mut(&Primitive::Mate).unwrap().p[0][0] += 0.5;
        std::fs::write(&path, serde_json::to_vec(&file).unwrap()).unwrap();
        let err = Operators::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("operators.json") && err.contains("Mate") && err.contains("sums to 1.5"),
            "{err}"
        );
        // A negative entry that keeps the sum at 1 is named as such, not as "sum 1".
        let mut file = sample();
        let row = &mut file.actions.get_mut(&Primitive::Mate).unwrap().p[0];
        let (a, b) = (row[0], row[1]);
        row[0] = a - 0.5;
        row[1] = b + 0.5;
        std::fs::write(&path, serde_json::to_vec(&file).unwrap()).unwrap();
        let err = Operators::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("actions.Mate.P") && err.contains(&format!("is {}", a - 0.5)),
            "{err}"
        );
        std::fs::write(&path, b"{\"format\": 1}").unwrap();
        assert!(
            Operators::load(&path)
                .unwrap_err()
                .to_string()
                .contains("not an operators file")
        );
        let mut file = sample();
        file.k = 3;
        std::fs::write(&path, serde_json::to_vec(&file).unwrap()).unwrap();
        assert!(Operators::load(&path).is_err());
    }
}
