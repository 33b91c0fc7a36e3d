//! Pair relations (paper §4.2, docs/design.md §3), computed at the class level in time linear
//! in the number of images:
//!
//! - an image's class is its subsequent action sequence in its demonstration (its
//!   suffix), its group is (sequence type, position);
//! - two classes are exclusive when images of both occur at different positions of one
//!   demonstration (which lifts exclusivity through inclusive sets);
//! - two images of one class are inclusive; every other pair is independent. Exclusive
//!   wins over inclusive.
//!
//! Counts are exact and closed-form (n·(n−1)/2 within a class, nₐ·n_b across classes);
//! image pairs are only materialised for the `pairs` table, in full up to a cap and as a
//! seeded stratified sample above it.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};

use rand::distributions::{Distribution, WeightedIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use unbolt_schemas::{
    ClassRelationRow, ClassRow, PairRow, Primitive, Relation, SequenceType, StepRow,
};

/// How relate treats a retried primitive in a class (an image's action suffix).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Retries {
    /// The suffix as it is: MMID and MID are two classes, exclusive (both occur in one
    /// AMMID demonstration). The paper's.
    Distinct,
    /// Repeats collapsed (MMID → MID, PPMID → PMID): a retry is taken to show the same
    /// state again, so its images are inclusive with the class it repeats. The default.
    #[default]
    Collapsed,
}

unbolt_schemas::vocabulary!(Retries {
    Distinct => "distinct": "the suffix as it is: a retried class is its own class (the paper's)",
    Collapsed => "collapsed": "repeated primitives collapsed: MMID is MID, PPMID is PMID (the default)",
});

/// Every image's class and group.
#[derive(Debug, Clone, PartialEq)]
pub struct Classes {
    /// One row per image, in image-id order.
    pub rows: Vec<ClassRow>,
    /// The class names (suffixes), indexed by class id (sorted).
    pub names: Vec<String>,
    /// The groups, indexed by group id (sorted): (sequence type, position).
    pub groups: Vec<(String, u32)>,
}

impl Classes {
    /// Images per class, indexed by class id.
    pub fn sizes(&self) -> Vec<u64> {
        let mut sizes = vec![0u64; self.names.len()];
        for r in &self.rows {
            sizes[r.class_id as usize] += 1;
        }
        sizes
    }
}

/// Assigns classes and groups from the steps table.
pub fn classify(
    steps: &[StepRow],
    sequence_types: &HashMap<String, SequenceType>,
    retries: Retries,
) -> Classes {
    let mut by_episode: BTreeMap<&str, Vec<&StepRow>> = BTreeMap::new();
    for s in steps {
        by_episode.entry(s.episode_id.as_str()).or_default().push(s);
    }
    // (image, episode, step, suffix, sequence type's letters, sequence type)
    let mut raw: Vec<(u64, String, u32, String, String, SequenceType)> = Vec::new();
    for (episode, mut ep_steps) in by_episode {
        ep_steps.sort_by_key(|s| s.step);
        let letters: Vec<char> = ep_steps
            .iter()
            .map(|s| s.action.map_or('?', Primitive::letter))
            .collect();
        let sequence_type = sequence_types.get(episode).cloned().unwrap_or_else(|| {
            SequenceType::new(ep_steps.iter().skip(1).filter_map(|s| s.action).collect())
        });
        // Groups sort by the letters, as the table has always numbered them.
        let letters_of_type = sequence_type.to_string();
        for (i, s) in ep_steps.iter().enumerate() {
            if let Some(image_id) = s.image_id {
                let mut suffix: Vec<char> = letters[i + 1..].to_vec();
                if retries == Retries::Collapsed {
                    suffix.dedup();
                }
                let suffix: String = suffix.into_iter().collect();
                raw.push((
                    image_id,
                    episode.to_owned(),
                    s.step,
                    suffix,
                    letters_of_type.clone(),
                    sequence_type.clone(),
                ));
            }
        }
    }
    raw.sort_by_key(|r| r.0);
    let names: Vec<String> = raw
        .iter()
        .map(|r| r.3.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let groups: Vec<(String, u32)> = raw
        .iter()
        .map(|r| (r.4.clone(), r.2))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let class_index: HashMap<&str, u32> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i as u32))
        .collect();
    let group_index: HashMap<(&str, u32), u32> = groups
        .iter()
        .enumerate()
        .map(|(i, g)| ((g.0.as_str(), g.1), i as u32))
        .collect();
    let rows = raw
        .iter()
        .map(
            |(image_id, episode, step, suffix, ty, sequence_type)| ClassRow {
                image_id: *image_id,
                episode_id: episode.clone(),
                step: *step,
                suffix: suffix.clone(),
                class_id: class_index[suffix.as_str()],
                sequence_type: sequence_type.clone(),
                position: *step,
                group_id: group_index[&(ty.as_str(), *step)],
            },
        )
        .collect();
    Classes {
        rows,
        names,
        groups,
    }
}

/// The relation of every class pair (a ≤ b), with the number of image pairs each
/// stands for.
pub fn class_relations(classes: &Classes) -> Vec<ClassRelationRow> {
    let sizes = classes.sizes();
    // Class pairs seen at different positions of one demonstration.
    let mut exclusive: HashSet<(u32, u32)> = HashSet::new();
    let mut by_episode: HashMap<&str, Vec<u32>> = HashMap::new();
    for r in &classes.rows {
        by_episode
            .entry(r.episode_id.as_str())
            .or_default()
            .push(r.class_id);
    }
    for ids in by_episode.values() {
        for (i, &a) in ids.iter().enumerate() {
            // One class twice in a demonstration is a collapsed retry: the same state
            // seen again, not a pair of exclusive ones.
            for &b in ids[i + 1..].iter().filter(|&&b| b != a) {
                exclusive.insert((a.min(b), a.max(b)));
            }
        }
    }
    let k = classes.names.len() as u32;
    let mut rows = Vec::new();
    for a in 0..k {
        for b in a..k {
            let (na, nb) = (sizes[a as usize], sizes[b as usize]);
            let (relation, image_pairs) = if exclusive.contains(&(a, b)) {
                (Relation::Exclusive, na * nb)
            } else if a == b {
                (Relation::Inclusive, na * na.saturating_sub(1) / 2)
            } else {
                (Relation::Independent, na * nb)
            };
            rows.push(ClassRelationRow {
                class_a: a,
                class_b: b,
                suffix_a: classes.names[a as usize].clone(),
                suffix_b: classes.names[b as usize].clone(),
                relation,
                image_pairs,
            });
        }
    }
    rows
}

/// Unordered image pairs per relation.
pub fn pair_counts(relations: &[ClassRelationRow]) -> BTreeMap<String, u64> {
    let mut counts: BTreeMap<String, u64> = Relation::ALL
        .iter()
        .map(|r| (r.name().to_owned(), 0))
        .collect();
    for r in relations {
        *counts.entry(r.relation.name().to_owned()).or_default() += r.image_pairs;
    }
    counts
}

/// How the `pairs` table was made.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairsInfo {
    /// True when the pairs are a stratified sample rather than all pairs.
    pub sampled: bool,
    /// Pairs per relation in the table.
    pub written: BTreeMap<String, u64>,
    /// Pairs per relation in the whole dataset.
    pub total: BTreeMap<String, u64>,
}

/// The image pairs: all of them when there are at most `cap`, else up to `cap / 3` per
/// relation drawn uniformly (without repeats) from that relation's pairs.
pub fn pairs(
    classes: &Classes,
    relations: &[ClassRelationRow],
    cap: u64,
    seed: u64,
) -> (Vec<PairRow>, PairsInfo) {
    let total = pair_counts(relations);
    let all: u64 = total.values().sum();
    if all <= cap {
        let info = PairsInfo {
            sampled: false,
            written: total.clone(),
            total,
        };
        return (every_pair(classes, relations), info);
    }
    let (out, written) = sample_pairs(classes, relations, cap, seed);
    (
        out,
        PairsInfo {
            sampled: true,
            written,
            total,
        },
    )
}

/// Every image pair, in image order.
fn every_pair(classes: &Classes, relations: &[ClassRelationRow]) -> Vec<PairRow> {
    let relation_of: HashMap<(u32, u32), Relation> = relations
        .iter()
        .map(|r| ((r.class_a, r.class_b), r.relation))
        .collect();
    let rel = |a: u32, b: u32| relation_of[&(a.min(b), a.max(b))];
    let rows = &classes.rows;
    let mut out = Vec::new();
    for i in 0..rows.len() {
        for j in i + 1..rows.len() {
            out.push(PairRow {
                image_a: rows[i].image_id,
                image_b: rows[j].image_id,
                relation: rel(rows[i].class_id, rows[j].class_id),
            });
        }
    }
    out
}

/// Up to `cap / 3` distinct pairs per relation, drawn with one seeded RNG relation by
/// relation; returns them and how many each relation got.
fn sample_pairs(
    classes: &Classes,
    relations: &[ClassRelationRow],
    cap: u64,
    seed: u64,
) -> (Vec<PairRow>, BTreeMap<String, u64>) {
    let mut members: Vec<Vec<u64>> = vec![Vec::new(); classes.names.len()];
    for r in &classes.rows {
        members[r.class_id as usize].push(r.image_id);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let per_relation = cap / Relation::ALL.len() as u64;
    let mut out = Vec::new();
    let mut written = BTreeMap::new();
    for relation in Relation::ALL {
        let strata: Vec<&ClassRelationRow> = relations
            .iter()
            .filter(|r| r.relation == relation && r.image_pairs > 0)
            .collect();
        let available: u64 = strata.iter().map(|r| r.image_pairs).sum();
        let target = per_relation.min(available);
        written.insert(relation.name().to_owned(), target);
        if target == 0 {
            continue;
        }
        let Ok(pick) = WeightedIndex::new(strata.iter().map(|r| r.image_pairs)) else {
            continue;
        };
        let mut taken: HashSet<(u64, u64)> = HashSet::new();
        while (taken.len() as u64) < target {
            let s = strata[pick.sample(&mut rng)];
            let (ca, cb) = (&members[s.class_a as usize], &members[s.class_b as usize]);
            let a = ca[rng.gen_range(0..ca.len())];
            let b = cb[rng.gen_range(0..cb.len())];
            if a == b {
                continue;
            }
            let key = (a.min(b), a.max(b));
            if taken.insert(key) {
                out.push(PairRow {
                    image_a: key.0,
                    image_b: key.1,
                    relation,
                });
            }
        }
    }
    (out, written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dataset() -> (Vec<StepRow>, HashMap<String, SequenceType>) {
        let mut steps = Vec::new();
        let mut types = HashMap::new();
        let mut next = 0;
        for (i, ty) in ["AID", "AMID", "AID", "APID", "AMMID", "APMID", "AMID"]
            .iter()
            .enumerate()
        {
            let id = format!("e{i}");
            let ep = crate::demonstration_steps(&id, ty, next);
            next += ep.iter().filter(|s| s.image_id.is_some()).count() as u64;
            steps.extend(ep);
            types.insert(id, ty.parse().unwrap());
        }
        (steps, types)
    }

    /// The relation of two images straight from the definition, pair by pair.
    fn brute_force(classes: &Classes) -> BTreeMap<(u64, u64), Relation> {
        let rows = &classes.rows;
        let mut out = BTreeMap::new();
        for i in 0..rows.len() {
            for j in i + 1..rows.len() {
                let (x, y) = (&rows[i], &rows[j]);
                // Exclusive: some demonstration has images of both classes at different positions.
                let exclusive = rows.iter().any(|p| {
                    p.suffix == x.suffix
                        && rows.iter().any(|q| {
                            q.episode_id == p.episode_id
                                && q.suffix == y.suffix
                                && q.position != p.position
                        })
                });
                let relation = if exclusive {
                    Relation::Exclusive
                } else if x.suffix == y.suffix {
                    Relation::Inclusive
                } else {
                    Relation::Independent
                };
                out.insert((x.image_id, y.image_id), relation);
            }
        }
        out
    }

    /// The (class, position) of each image of one episode.
    fn suffixes<'a>(classes: &'a Classes, episode: &str) -> Vec<(&'a str, u32)> {
        classes
            .rows
            .iter()
            .filter(|r| r.episode_id == episode)
            .map(|r| (r.suffix.as_str(), r.position))
            .collect()
    }

    #[test]
    fn classes_are_suffixes_and_groups_are_type_and_position() {
        let (steps, types) = dataset();
        let classes = classify(&steps, &types, Retries::Distinct);
        assert_eq!(classes.names, ["ID", "MID", "MMID", "PID", "PMID"]);
        let e4 = suffixes(&classes, "e4");
        assert_eq!(e4, [("MMID", 1), ("MID", 2), ("ID", 3)]);
        assert!(classes.groups.contains(&("AMMID".to_owned(), 3)));
    }

    #[test]
    fn collapsed_retries_join_the_class_they_repeat() {
        let (steps, types) = dataset();
        let classes = classify(&steps, &types, Retries::Collapsed);
        assert_eq!(classes.names, ["ID", "MID", "PID", "PMID"]);
        let e4 = suffixes(&classes, "e4");
        assert_eq!(e4, [("MID", 1), ("MID", 2), ("ID", 3)]);
        let relations = class_relations(&classes);
        let of = |a: &str, b: &str| {
            relations
                .iter()
                .find(|r| r.suffix_a == a && r.suffix_b == b)
                .map(|r| r.relation)
        };
        // The AMMID demonstration's two images are one state seen twice: inclusive.
        assert_eq!(of("MID", "MID"), Some(Relation::Inclusive));
        assert_eq!(of("ID", "MID"), Some(Relation::Exclusive));
        // The distinct reading keeps the paper's classes, MMID exclusive with MID.
        let distinct = class_relations(&classify(&steps, &types, Retries::Distinct));
        let mmid = distinct
            .iter()
            .find(|r| r.suffix_a == "MID" && r.suffix_b == "MMID")
            .unwrap();
        assert_eq!(mmid.relation, Relation::Exclusive);
    }

    #[test]
    fn class_relations_match_a_brute_force_pair_enumeration() {
        let (steps, types) = dataset();
        let classes = classify(&steps, &types, Retries::Distinct);
        let relations = class_relations(&classes);
        let brute = brute_force(&classes);
        let (pairs, info) = pairs(&classes, &relations, u64::MAX, 0);
        assert!(!info.sampled);
        assert_eq!(pairs.len(), brute.len());
        for p in &pairs {
            assert_eq!(
                p.relation,
                brute[&(p.image_a, p.image_b)],
                "pair {} {}",
                p.image_a,
                p.image_b
            );
        }
        let mut counted: BTreeMap<String, u64> = BTreeMap::new();
        for r in brute.values() {
            *counted.entry(r.to_string()).or_default() += 1;
        }
        let closed_form = pair_counts(&relations);
        for (relation, n) in &closed_form {
            assert_eq!(
                counted.get(relation).copied().unwrap_or(0),
                *n,
                "{relation}"
            );
        }
    }

    #[test]
    fn counts_are_closed_form() {
        let (steps, types) = dataset();
        let classes = classify(&steps, &types, Retries::Distinct);
        let sizes = classes.sizes();
        let n: u64 = sizes.iter().sum();
        let counts = pair_counts(&class_relations(&classes));
        assert_eq!(counts.values().sum::<u64>(), n * (n - 1) / 2);
        assert_eq!(
            counts["inclusive"],
            sizes
                .iter()
                .map(|s| s * s.saturating_sub(1) / 2)
                .sum::<u64>()
        );
        // By hand: an image after every primitive but Insert and Disassemble, so 14
        // images in classes ID 7, MID 4 (two AMID, AMMID, APMID), MMID 1, PID 1, PMID 1.
        assert_eq!(classes.names, ["ID", "MID", "MMID", "PID", "PMID"]);
        assert_eq!(sizes, [7, 4, 1, 1, 1]);
        assert_eq!(n * (n - 1) / 2, 91);
        // Inclusive: 7·6/2 + 4·3/2 = 27. Exclusive (seen together in AMID, APID, AMMID
        // or APMID): ID–MID 28, ID–PID 7, ID–MMID 7, MID–MMID 4, ID–PMID 7, MID–PMID 4,
        // 57 in all. Independent, the rest: MID–PID 4, MMID–PID, MMID–PMID, PID–PMID 1
        // each, 7.
        let expected: BTreeMap<String, u64> =
            [("exclusive", 57), ("inclusive", 27), ("independent", 7)]
                .into_iter()
                .map(|(relation, count)| (relation.to_owned(), count))
                .collect();
        assert_eq!(counts, expected);
    }

    #[test]
    fn above_the_cap_pairs_are_a_stratified_sample_of_real_pairs() {
        let (steps, types) = dataset();
        let classes = classify(&steps, &types, Retries::Distinct);
        let relations = class_relations(&classes);
        let brute = brute_force(&classes);
        let (pairs, info) = pairs(&classes, &relations, 12, 3);
        assert!(info.sampled);
        for relation in Relation::ALL {
            let n = pairs.iter().filter(|p| p.relation == relation).count() as u64;
            assert_eq!(n, info.written[relation.name()]);
            assert_eq!(n, 4.min(info.total[relation.name()]));
        }
        let distinct: HashSet<(u64, u64)> = pairs.iter().map(|p| (p.image_a, p.image_b)).collect();
        assert_eq!(distinct.len(), pairs.len(), "no repeats");
        for p in &pairs {
            assert_eq!(p.relation, brute[&(p.image_a, p.image_b)]);
        }
        let (again, _) = super::pairs(&classes, &relations, 12, 3);
        assert_eq!(pairs, again, "seeded");
    }
}
