//! The relation tables (`relations/`), made by relate: each image's class and group, the
//! relation of every class pair, and materialised image pairs.

use crate::table::table;
use crate::{Relation, SequenceType};

table! {
    /// One row of `relations/classes`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ClassRow {
        const NAME = "classes";
        const PATH = "relations/classes.parquet";
        /// The image.
        image_id: u64,
        /// Its episode.
        episode_id: String,
        /// Its step.
        step: u32,
        /// Its subsequent action letters (the class name; empty after the last
        /// primitive).
        suffix: String,
        /// Class id (index of the suffix in sorted order).
        class_id: u32,
        /// Its episode's sequence type.
        sequence_type: SequenceType,
        /// Its position in the demonstration (the step).
        position: u32,
        /// Group id (index of (sequence type, position) in sorted order).
        group_id: u32,
    }
}

table! {
    /// One row of `relations/class_relations`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ClassRelationRow {
        const NAME = "class_relations";
        const PATH = "relations/class_relations.parquet";
        /// The first class (class_a ≤ class_b).
        class_a: u32,
        /// The second class.
        class_b: u32,
        /// class_a's suffix.
        suffix_a: String,
        /// class_b's suffix.
        suffix_b: String,
        /// How the two classes relate.
        relation: Relation,
        /// Unordered image pairs it stands for.
        image_pairs: u64,
    }
}

table! {
    /// One row of `relations/pairs`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct PairRow {
        const NAME = "pairs";
        const PATH = "relations/pairs.parquet";
        /// The smaller image id.
        image_a: u64,
        /// The larger image id.
        image_b: u64,
        /// How the two images relate.
        relation: Relation,
    }
}
