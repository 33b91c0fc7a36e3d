//! State transition prediction (paper §4.3, Equ. 4; docs/design.md §4).
//!
//! States are the k image clusters, the symbolic readings s0, s1, s2 and an absorbing
//! ⊥ ("no demonstrated outcome"), in that order. A group is a (sequence type, position)
//! of the demonstrations, symbolic observations included. N_cs (states × groups) counts
//! the observations of each group in each state; Q is N_cs normalised per state (row),
//! K is N_cs normalised per group and stored groups × states, as the paper defines it
//! (K_ij = the share of state j in group i). T^a (groups × groups) is 1 where action a
//! leads from one group to the next in the demonstrations. P^a = Q·T^a·K, plus a ⊥
//! column holding the mass a row lacks and a ⊥ row that stays in ⊥, so that every row
//! of P^a is a distribution and every prediction S·P^a is one too.

use std::collections::BTreeMap;

use ndarray::{Array1, Array2, ArrayView1};
use serde::{Deserialize, Serialize};
use unbolt_schemas::{Primitive, SequenceType, Symbol};

use crate::SymbolsError;

/// What one step of a demonstration observed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observed {
    /// An image, in the given cluster (0..k).
    Image(usize),
    /// A symbolic reading.
    Symbol(Symbol),
}

/// One step of a demonstration: the primitive that led to it (none for the first) and
/// what was observed after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemoStep {
    /// The primitive executed before the observation; `None` for the initial reading.
    pub action: Option<Primitive>,
    /// The observation.
    pub observed: Observed,
}

/// A demonstration's steps, in order (the first is the initial s0 reading).
pub type Demonstration = Vec<DemoStep>;

/// The index of every state of a space with `k` clusters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateSpace {
    /// Image clusters.
    pub k: usize,
}

impl StateSpace {
    /// Number of states: k clusters, s0, s1, s2 and ⊥.
    pub fn len(self) -> usize {
        self.k + 4
    }

    /// Never empty (the symbolic states and ⊥ are always there).
    pub fn is_empty(self) -> bool {
        false
    }

    /// Index of a symbolic state.
    pub fn symbol(self, s: Symbol) -> usize {
        self.k
            + match s {
                Symbol::S0 => 0,
                Symbol::S1 => 1,
                Symbol::S2 => 2,
            }
    }

    /// Index of ⊥.
    pub fn bottom(self) -> usize {
        self.k + 3
    }

    /// Index of an observation's state.
    pub fn observed(self, o: Observed) -> Result<usize, SymbolsError> {
        match o {
            Observed::Image(c) if c < self.k => Ok(c),
            Observed::Image(c) => Err(SymbolsError::Param {
                name: "cluster",
                reason: format!("cluster {c} is not below k = {}", self.k),
            }),
            Observed::Symbol(s) => Ok(self.symbol(s)),
        }
    }

    /// The state names: c0…c{k−1}, s0, s1, s2, ⊥.
    pub fn names(self) -> Vec<String> {
        (0..self.k)
            .map(|c| format!("c{c}"))
            .chain(Symbol::ALL.iter().map(|s| s.name().to_owned()))
            .chain(std::iter::once(BOTTOM.to_owned()))
            .collect()
    }

    /// A distribution with all its mass on one state.
    pub fn one_hot(self, state: usize) -> Array1<f64> {
        let mut v = Array1::zeros(self.len());
        v[state] = 1.0;
        v
    }
}

/// The name of the absorbing "no demonstrated outcome" state.
pub const BOTTOM: &str = "⊥";

/// A group: the observations at one position of one sequence type.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Group {
    /// The demonstration's sequence type, e.g. AMID.
    pub sequence_type: String,
    /// The step index (0 = the initial s0 reading).
    pub position: usize,
}

/// A primitive's matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionMatrices {
    /// T^a (groups × groups), 0 or 1.
    pub t: Array2<f64>,
    /// P^a (states × states), every row a distribution.
    pub p: Array2<f64>,
}

/// Everything state transition prediction learned from the demonstrations.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrices {
    /// The state indices.
    pub space: StateSpace,
    /// The groups, sorted.
    pub groups: Vec<Group>,
    /// N_cs (states × groups).
    pub n_cs: Array2<f64>,
    /// Q: N_cs normalised per state (rows of states never observed are zero).
    pub q: Array2<f64>,
    /// K (groups × states): N_cs normalised per group.
    pub k: Array2<f64>,
    /// T^a and P^a of every primitive.
    pub actions: BTreeMap<Primitive, ActionMatrices>,
}

/// The sequence type of a demonstration (its primitives in order).
pub fn sequence_type(demo: &[DemoStep]) -> SequenceType {
    SequenceType::new(demo.iter().filter_map(|s| s.action).collect())
}

/// Builds N_cs, Q, K, T^a and P^a from demonstrations whose images are assigned to one
/// of `k` clusters.
pub fn build_matrices(k: usize, demos: &[Demonstration]) -> Result<Matrices, SymbolsError> {
    let space = StateSpace { k };
    if demos.is_empty() {
        return Err(SymbolsError::NoDemonstrations);
    }
    // Every (type, position) group, sorted, and its index.
    let mut group_index: BTreeMap<Group, usize> = BTreeMap::new();
    for demo in demos {
        let ty = sequence_type(demo).to_string();
        for position in 0..demo.len() {
            group_index.insert(
                Group {
                    sequence_type: ty.clone(),
                    position,
                },
                0,
            );
        }
    }
    for (i, v) in group_index.values_mut().enumerate() {
        *v = i;
    }
    let groups: Vec<Group> = group_index.keys().cloned().collect();
    let g = groups.len();
    let mut n_cs = Array2::<f64>::zeros((space.len(), g));
    let mut t: BTreeMap<Primitive, Array2<f64>> = Primitive::ALL
        .iter()
        .map(|p| (*p, Array2::zeros((g, g))))
        .collect();
    for demo in demos {
        let ty = sequence_type(demo).to_string();
        let gi = |position: usize| {
            group_index[&Group {
                sequence_type: ty.clone(),
                position,
            }]
        };
        for (position, step) in demo.iter().enumerate() {
            n_cs[[space.observed(step.observed)?, gi(position)]] += 1.0;
            if position > 0 {
                let action = step.action.ok_or_else(|| SymbolsError::Param {
                    name: "demonstration",
                    reason: format!("step {position} of a {ty} demonstration has no action"),
                })?;
                if let Some(m) = t.get_mut(&action) {
                    m[[gi(position - 1), gi(position)]] = 1.0;
                }
            }
        }
    }
    let q = normalise_rows(&n_cs);
    let k_matrix = normalise_rows(&n_cs.t().to_owned());
    let actions = t
        .into_iter()
        .map(|(a, t)| {
            let p = predict_matrix(space, &q, &t, &k_matrix);
            (a, ActionMatrices { t, p })
        })
        .collect();
    Ok(Matrices {
        space,
        groups,
        n_cs,
        q,
        k: k_matrix,
        actions,
    })
}

/// Each row divided by its sum (zero rows stay zero).
fn normalise_rows(m: &Array2<f64>) -> Array2<f64> {
    let mut out = m.clone();
    for mut row in out.rows_mut() {
        let s = row.sum();
        if s > 0.0 {
            row /= s;
        }
    }
    out
}

/// P^a = Q·T^a·K, with the mass a row lacks moved to ⊥ and ⊥ absorbing.
fn predict_matrix(
    space: StateSpace,
    q: &Array2<f64>,
    t: &Array2<f64>,
    k: &Array2<f64>,
) -> Array2<f64> {
    let mut p = q.dot(t).dot(k);
    let bottom = space.bottom();
    for (i, mut row) in p.rows_mut().into_iter().enumerate() {
        if i == bottom {
            row.fill(0.0);
            row[bottom] = 1.0;
            continue;
        }
        let missing = (1.0 - row.sum()).max(0.0);
        row[bottom] += missing;
    }
    p
}

/// S·P: the distribution after applying a primitive to the distribution `s`.
pub fn predict(s: ArrayView1<f64>, p: &Array2<f64>) -> Array1<f64> {
    s.dot(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Primitive::*;

    fn step(action: Option<Primitive>, observed: Observed) -> DemoStep {
        DemoStep { action, observed }
    }

    /// s0 →A→ image(c) →…→ s1 →D→ s2 for a sequence of (action, cluster) image steps.
    fn demo(images: &[(Primitive, usize)], last: Primitive) -> Demonstration {
        let mut d = vec![step(None, Observed::Symbol(Symbol::S0))];
        d.extend(
            images
                .iter()
                .map(|(a, c)| step(Some(*a), Observed::Image(*c))),
        );
        d.push(step(Some(last), Observed::Symbol(Symbol::S1)));
        d.push(step(Some(Disassemble), Observed::Symbol(Symbol::S2)));
        d
    }

    #[test]
    fn matrices_by_hand_with_a_repeated_primitive() {
        // Two clusters: 0 = "misaligned", 1 = "aligned".
        // AID: s0 →A→ c1 →I→ s1 →D→ s2.
        // AMID: s0 →A→ c0 →M→ c1 →I→ s1 →D→ s2.
        // AMMID: s0 →A→ c0 →M→ c0 →M→ c1 →I→ s1 →D→ s2 (a failed Mate).
        let demos = vec![
            demo(&[(Approach, 1)], Insert),
            demo(&[(Approach, 0), (Mate, 1)], Insert),
            demo(&[(Approach, 0), (Mate, 0), (Mate, 1)], Insert),
        ];
        let m = build_matrices(2, &demos).unwrap();
        let sp = m.space;
        assert_eq!(sp.len(), 6);
        assert_eq!(m.groups.len(), 4 + 5 + 6);
        let gi = |ty: &str, pos: usize| {
            m.groups
                .iter()
                .position(|g| g.sequence_type == ty && g.position == pos)
                .unwrap()
        };
        // N_cs: c0 holds AMID@1, AMMID@1, AMMID@2; c1 holds AID@1, AMID@2, AMMID@3.
        assert_eq!(m.n_cs.row(0).sum(), 3.0);
        assert_eq!(m.n_cs[[0, gi("AMMID", 2)]], 1.0);
        assert_eq!(m.n_cs[[1, gi("AID", 1)]], 1.0);
        assert_eq!(m.n_cs.row(sp.symbol(Symbol::S0)).sum(), 3.0);
        assert_eq!(m.n_cs.row(sp.bottom()).sum(), 0.0);
        // Q row of c0: a third on each of its groups; K row of a group: one-hot.
        assert!((m.q[[0, gi("AMID", 1)]] - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(m.k[[gi("AMMID", 2), 0]], 1.0);
        // T^Mate: AMMID@1 → AMMID@2, AMMID@2 → AMMID@3, AMID@1 → AMID@2.
        let t_mate = &m.actions[&Mate].t;
        assert_eq!(t_mate.sum(), 3.0);
        assert_eq!(t_mate[[gi("AMMID", 1), gi("AMMID", 2)]], 1.0);
        // P^Mate from c0: AMID@1 → c1, AMMID@1 → c0, AMMID@2 → c1: 2/3 c1, 1/3 c0.
        let p_mate = &m.actions[&Mate].p;
        assert!((p_mate[[0, 1]] - 2.0 / 3.0).abs() < 1e-12);
        assert!((p_mate[[0, 0]] - 1.0 / 3.0).abs() < 1e-12);
        // Mate from c1 was never demonstrated: all to ⊥.
        assert_eq!(p_mate[[1, sp.bottom()]], 1.0);
        // Insert from c1 → s1; from c0 never demonstrated → ⊥.
        let p_insert = &m.actions[&Insert].p;
        assert_eq!(p_insert[[1, sp.symbol(Symbol::S1)]], 1.0);
        assert_eq!(p_insert[[0, sp.bottom()]], 1.0);
        // Approach from s0: 1/3 c1 (AID), 2/3 c0.
        let p_approach = &m.actions[&Approach].p;
        let s0 = sp.symbol(Symbol::S0);
        assert!((p_approach[[s0, 1]] - 1.0 / 3.0).abs() < 1e-12);
        assert!((p_approach[[s0, 0]] - 2.0 / 3.0).abs() < 1e-12);
        // Push was never demonstrated at all.
        assert_eq!(m.actions[&Push].t.sum(), 0.0);
        // Every row of every P^a is a distribution, and ⊥ is absorbing.
        for a in m.actions.values() {
            for row in a.p.rows() {
                assert!((row.sum() - 1.0).abs() < 1e-12, "{row}");
                assert!(row.iter().all(|v| *v >= 0.0));
            }
            assert_eq!(a.p[[sp.bottom(), sp.bottom()]], 1.0);
        }
        // A prediction from a mixture is a distribution.
        let mut s = Array1::zeros(sp.len());
        s[0] = 0.5;
        s[1] = 0.5;
        let next = predict(s.view(), p_mate);
        assert!((next.sum() - 1.0).abs() < 1e-12);
        assert!((next[sp.bottom()] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn names_and_errors() {
        let sp = StateSpace { k: 2 };
        assert_eq!(sp.names(), ["c0", "c1", "s0", "s1", "s2", "⊥"]);
        assert!(matches!(
            build_matrices(2, &[]),
            Err(SymbolsError::NoDemonstrations)
        ));
        let bad = vec![demo(&[(Approach, 5)], Insert)];
        assert!(build_matrices(2, &bad).is_err());
    }
}
