//! Table schemas, record types and ROS 2 message definitions shared by every stage.
//!
//! It also reads and writes the tables as Parquet (`table_io`), so that every stage
//! uses one implementation of that.
//!
//! This crate is the single source of truth for what crosses a stage boundary: the task's
//! vocabulary (primitives, symbolic states, sequence types and the other words the
//! tables store), every table declared once (`table!`: name, path, columns; the Arrow
//! schema, encoder and decoder follow from it), the ROS 2 messages of the raw logs (with
//! the `.msg` files under `schemas/ros/` they are generated from), and the default topic
//! names.

mod cells;
mod columns;
mod eval_summary;
mod eval_tables;
mod image_prep;
mod learn_tables;
mod learning_curve;
mod markdown;
mod params;
mod relation_tables;
mod ros;
mod symbol_tables;
mod table;
mod table_io;
#[cfg(test)]
mod table_samples;
#[cfg(test)]
mod table_tests;
mod tables;
mod task;
mod topics;
mod vocabulary;

pub use cells::PerStep;
pub use columns::{META_SCHEMA_VERSION, META_TABLE, TABLE_SCHEMA_VERSION, TableError};
pub use eval_summary::{
    EvalSummary, Intervals, PAPER_DYNAMIC, PAPER_STATIC, Rates, difference_95, dynamic_condition,
    dynamic_condition_sigma, hits, paper_dynamic, wilson_95, with_interval,
};
pub use eval_tables::EvalEpisodeRow;
pub use image_prep::ImagePrep;
pub use learn_tables::{LatentRow, TrainLogRow};
pub use learning_curve::{
    CURVE_CELLS, CurvePanel, CurvePoint, CurveRates, CurveSeries, LearningCurve, curve_plot,
    curve_table, findings, spread,
};
pub use markdown::MarkdownTable;
#[doc(hidden)]
pub use params::test_declared as __test_declared;
pub use params::{Documented, FieldDoc, Number, OutOfRange, Valid};
pub use relation_tables::{ClassRelationRow, ClassRow, PairRow};
pub use ros::{
    ActionPrimitiveMsg, BeliefMsg, CompressedImageMsg, EpisodeEndMsg, EpisodeStartMsg,
    GroundTruthMsg, HeaderMsg, ImageMsg, MessageType, SchemaError, SymbolicReadingMsg, TimeMsg,
    schema_text,
};
pub use symbol_tables::{ClusterLabelRow, PsgRow, SweepTableRow};
pub use table::{Table, column};
pub use table_io::{
    IMAGE_ROWS_PER_GROUP, RowGroup, TableIoError, TableWriter, for_each_batch, read_row_group,
    read_rows, row_groups, table_files, write_rows, write_rows_with_metadata, write_table,
};
pub use tables::{EpisodeRow, GroundTruthRow, ImageRow, StepRow};
pub use task::{ObservationKind, ParseError, Policy, Primitive, Relation, SequenceType, Symbol};
pub use topics::Topics;
pub use vocabulary::{Vocabulary, assert_serde_names};
