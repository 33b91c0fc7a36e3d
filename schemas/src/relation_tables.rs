//! The relation tables (`relations/`), made by relate: each image's class and group, the
//! relation of every class pair, and materialised image pairs.

use crate::table::table;
use crate::{Relation, SequenceType, col};

table! {
    /// One row of `relations/classes`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ClassRow {
        const NAME = "classes";
        const PATH = "relations/classes.parquet";
        /// The image.
        image_id: u64 = col::IMAGE_ID,
        /// Its episode.
        episode_id: String = col::EPISODE_ID,
        /// Its step.
        step: u32 = col::STEP,
        /// Its subsequent action letters (the class name; empty after the last
        /// primitive).
        suffix: String = col::SUFFIX,
        /// Class id (index of the suffix in sorted order).
        class_id: u32 = col::CLASS_ID,
        /// Its episode's sequence type.
        sequence_type: SequenceType = col::SEQUENCE_TYPE,
        /// Its position in the demonstration (the step).
        position: u32 = col::POSITION,
        /// Group id (index of (sequence type, position) in sorted order).
        group_id: u32 = col::GROUP_ID,
    }
}

table! {
    /// One row of `relations/class_relations`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ClassRelationRow {
        const NAME = "class_relations";
        const PATH = "relations/class_relations.parquet";
        /// The first class (class_a ≤ class_b).
        class_a: u32 = col::CLASS_A,
        /// The second class.
        class_b: u32 = col::CLASS_B,
        /// class_a's suffix.
        suffix_a: String = col::SUFFIX_A,
        /// class_b's suffix.
        suffix_b: String = col::SUFFIX_B,
        /// How the two classes relate.
        relation: Relation = col::RELATION,
        /// Unordered image pairs it stands for.
        image_pairs: u64 = col::IMAGE_PAIRS,
    }
}

table! {
    /// One row of `relations/pairs`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct PairRow {
        const NAME = "pairs";
        const PATH = "relations/pairs.parquet";
        /// The smaller image id.
        image_a: u64 = col::IMAGE_A,
        /// The larger image id.
        image_b: u64 = col::IMAGE_B,
        /// How the two images relate.
        relation: Relation = col::RELATION,
    }
}
