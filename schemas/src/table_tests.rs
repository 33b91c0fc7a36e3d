//! Every table against the layout it had before the tables were declared: the schemas
//! (names, types, nullability, metadata) and the Parquet bytes of sample rows are pinned
//! in `schemas/pinned/`, so that a change to either fails here; then the round trip of
//! every table and the errors of a batch that does not hold its rows.

use std::fmt::Write as _;
use std::sync::Arc;

use arrow::array::{ArrayRef, RecordBatch, StringArray, UInt32Array, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema};

use crate::table::assert_round_trip;
use crate::table_samples::*;
use crate::*;

fn render_type(t: &DataType) -> String {
    let item = |item: &Field| {
        let null = if item.is_nullable() {
            "null"
        } else {
            "not null"
        };
        format!("{} {:?} {null}", item.name(), item.data_type())
    };
    match t {
        DataType::FixedSizeList(i, len) => format!("FixedSizeList({len} x {})", item(i)),
        DataType::List(i) => format!("List({})", item(i)),
        other => format!("{other:?}"),
    }
}

fn render<T: Table>(shape: T::Shape) -> String {
    let schema = T::schema(shape);
    let mut meta: Vec<_> = schema.metadata().iter().collect();
    meta.sort();
    let mut s = format!("{} {meta:?}\n", T::NAME);
    for f in schema.fields() {
        let null = if f.is_nullable() { "null" } else { "not null" };
        let _ = writeln!(s, "  {} {} {null}", f.name(), render_type(f.data_type()));
        assert!(f.metadata().is_empty(), "{}", f.name());
    }
    s
}

/// Every table's rendered schema, in pin order.
fn all_schemas() -> Vec<String> {
    vec![
        render::<EpisodeRow>(()),
        render::<StepRow>(()),
        render::<ImageRow>(()),
        render::<GroundTruthRow>(()),
        render::<ClassRow>(()),
        render::<ClassRelationRow>(()),
        render::<PairRow>(()),
        render::<TrainLogRow>(()),
        render::<LatentRow>(2),
        render::<SweepTableRow>(()),
        render::<ClusterLabelRow>(()),
        render::<PsgRow>(3),
        render::<EvalEpisodeRow>(()),
    ]
}

#[test]
fn regression_schemas_unchanged() {
    assert_eq!(
        all_schemas().concat(),
        include_str!("../pinned/schemas.txt")
    );
}

/// The rule for renewing `schemas/pinned/schemas.txt`: the columns of a table at one
/// schema version never change. `schema_versions.txt` is append-only history, one line
/// per (table, version) with the BLAKE3 of its column lines; a renewal that changes a
/// table's columns without a new `TABLE_SCHEMA_VERSION` would need a second hash for the
/// same version, which this refuses.
#[test]
fn a_changed_schema_comes_with_a_new_schema_version() {
    let history = include_str!("../pinned/schema_versions.txt");
    let mut known = std::collections::BTreeMap::new();
    for line in history
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.split_whitespace().collect();
        let [table, version, hash] = parts[..] else {
            panic!("schema_versions.txt: `{line}` is not `table version hash`");
        };
        let earlier = known.insert((table, version), hash);
        assert!(
            earlier.is_none_or(|h| h == hash),
            "schema_versions.txt gives {table} two layouts at schema version {version}: bump TABLE_SCHEMA_VERSION instead"
        );
    }
    for rendered in all_schemas() {
        let (head, columns) = rendered.split_once('\n').unwrap();
        let table = head.split_whitespace().next().unwrap();
        let hash = blake3::hash(columns.as_bytes()).to_hex().to_string();
        match known.get(&(table, TABLE_SCHEMA_VERSION)) {
            Some(h) if *h == hash => {}
            Some(_) => panic!(
                "the columns of {table} changed at schema version {TABLE_SCHEMA_VERSION}: bump TABLE_SCHEMA_VERSION and append `{table} <new version> <hash>` lines to schemas/pinned/schema_versions.txt"
            ),
            None => panic!(
                "schemas/pinned/schema_versions.txt has no line for {table} at version {TABLE_SCHEMA_VERSION}: append `{table} {TABLE_SCHEMA_VERSION} {hash}`"
            ),
        }
    }
}

fn parquet_hash<T: Table>(rows: &[T], shape: T::Shape) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.parquet");
    write_rows(&path, rows, shape).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    format!("{} {}", T::NAME, blake3::hash(&bytes).to_hex())
}

#[test]
fn regression_parquet_bytes_unchanged() {
    let hashes = [
        parquet_hash(&episodes(), ()),
        parquet_hash(&steps(), ()),
        parquet_hash(&images(), ()),
        parquet_hash(&truth(), ()),
        parquet_hash(&classes(), ()),
        parquet_hash(&class_relations(), ()),
        parquet_hash(&pairs(), ()),
        parquet_hash(&training_log(f64::NAN), ()),
        parquet_hash(&latents(), 2),
        parquet_hash(&sweep(), ()),
        parquet_hash(&labels(), ()),
        parquet_hash(&psg(), 3),
        parquet_hash(&evaluations(), ()),
    ];
    assert_eq!(
        hashes.join("\n") + "\n",
        include_str!("../pinned/parquet_blake3.txt")
    );
}

#[test]
fn every_table_round_trips() {
    assert_round_trip(&episodes(), ());
    assert_round_trip(&steps(), ());
    assert_round_trip(&images(), ());
    assert_round_trip(&truth(), ());
    assert_round_trip(&classes(), ());
    assert_round_trip(&class_relations(), ());
    assert_round_trip(&pairs(), ());
    assert_round_trip(&training_log(-1.0), ());
    assert_round_trip(&latents(), 2);
    assert_round_trip(&sweep(), ());
    assert_round_trip(&labels(), ());
    assert_round_trip(&psg(), 3);
    assert_round_trip(&evaluations(), ());
    assert_round_trip::<StepRow>(&[], ());
}

#[test]
fn measures_are_named_after_their_columns() {
    let row = log_row(3, std::array::from_fn(|i| i as f64));
    let batch = TrainLogRow::to_batch(std::slice::from_ref(&row), ()).unwrap();
    for (name, value) in row.measures() {
        let column = batch.column_by_name(name).unwrap();
        let column = column
            .as_any()
            .downcast_ref::<arrow::array::Float64Array>()
            .unwrap();
        assert_eq!(column.value(0), value, "{name}");
    }
}

fn steps_batch(step: UInt32Array, action: StringArray) -> RecordBatch {
    let columns: Vec<(&str, ArrayRef)> = vec![
        ("episode_id", Arc::new(StringArray::from(vec!["e", "e"]))),
        ("step", Arc::new(step)),
        ("action", Arc::new(action)),
        (
            "observation",
            Arc::new(StringArray::from(vec!["symbol", "image"])),
        ),
        (
            "symbol",
            Arc::new(StringArray::from(vec![Some("s0"), None])),
        ),
        ("image_id", Arc::new(UInt64Array::from(vec![None, Some(4)]))),
        (
            "log_time_ns",
            Arc::new(arrow::array::Int64Array::from(vec![1, 2])),
        ),
    ];
    RecordBatch::try_from_iter(columns).unwrap()
}

#[test]
fn regression_a_null_in_a_numeric_column_is_an_error() {
    let b = steps_batch(
        UInt32Array::from(vec![Some(0), None]),
        StringArray::from(vec![None, Some("Approach")]),
    );
    let err = StepRow::from_batch(&b).unwrap_err();
    assert!(
        matches!(
            err,
            TableError::Null {
                table: "steps",
                column: "step",
                row: 1
            }
        ),
        "{err}"
    );
}

#[test]
fn regression_a_word_outside_its_vocabulary_is_an_error() {
    let b = steps_batch(
        UInt32Array::from(vec![0, 1]),
        StringArray::from(vec![None, Some("Unscrew")]),
    );
    let err = StepRow::from_batch(&b).unwrap_err().to_string();
    for part in ["steps", "`action`", "row 1", "Unscrew"] {
        assert!(err.contains(part), "{err} lacks {part}");
    }
}

#[test]
fn a_wrong_column_type_is_named() {
    let b = StepRow::to_batch(&steps(), ()).unwrap();
    let err = EpisodeRow::from_batch(&b).unwrap_err();
    assert!(err.to_string().contains("source_file"), "{err}");
    // A list column of other items is not read as one.
    let schema = Arc::new(Schema::new(vec![
        Field::new("image_id", DataType::UInt64, false),
        Field::new("cluster", DataType::UInt32, false),
        Field::new(
            "psg",
            DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, false)), 2),
            false,
        ),
    ]));
    let latents = LatentRow::to_batch(&latents(), 2).unwrap();
    let b = RecordBatch::try_new(
        schema,
        vec![
            latents.column(0).clone(),
            Arc::new(UInt32Array::from(vec![0, 1])),
            latents.column(1).clone(),
        ],
    )
    .unwrap();
    let err = PsgRow::from_batch(&b).unwrap_err().to_string();
    assert!(err.contains("`psg`") && err.contains("Float64"), "{err}");
}

#[test]
fn a_null_step_in_a_per_step_list_is_an_error() {
    let b = EvalEpisodeRow::to_batch(&evaluations(), ()).unwrap();
    let mut list = arrow::array::ListBuilder::new(arrow::array::Float64Builder::new());
    list.values().append_slice(&[0.2, 1.1]);
    list.values().append_null();
    list.append(true);
    list.append(true);
    let list: arrow::array::ArrayRef = Arc::new(list.finish());
    let schema = b.schema();
    let columns = schema.fields().iter().zip(b.columns()).map(|(f, c)| {
        let c = if f.name() == "belief_entropy_bits" {
            list.clone()
        } else {
            c.clone()
        };
        (f.name().clone(), c)
    });
    let b = RecordBatch::try_from_iter(columns).unwrap();
    let err = EvalEpisodeRow::from_batch(&b).unwrap_err();
    assert!(
        matches!(
            err,
            TableError::Null {
                table: "eval_episodes",
                column: "belief_entropy_bits",
                row: 0
            }
        ),
        "{err}"
    );
}

#[test]
fn lists_of_another_length_are_refused() {
    let err = LatentRow::to_batch(&latents(), 3).unwrap_err();
    assert!(
        matches!(
            err,
            TableError::Length {
                table: "latents",
                column: "mu",
                row: 0,
                len: 2,
                expected: 3
            }
        ),
        "{err}"
    );
}

#[test]
fn regression_table_paths_unchanged() {
    let paths = [
        EpisodeRow::PATH,
        StepRow::PATH,
        ImageRow::PATH,
        GroundTruthRow::PATH,
        ClassRow::PATH,
        ClassRelationRow::PATH,
        PairRow::PATH,
        TrainLogRow::PATH,
        LatentRow::PATH,
        SweepTableRow::PATH,
        ClusterLabelRow::PATH,
        PsgRow::PATH,
        EvalEpisodeRow::PATH,
    ];
    assert_eq!(
        paths.join(" "),
        "dataset/episodes.parquet dataset/steps.parquet dataset/images \
         dataset/ground_truth.parquet relations/classes.parquet \
         relations/class_relations.parquet relations/pairs.parquet \
         model/training_log.parquet latents.parquet clusters/sweep.parquet \
         clusters/labels.parquet clusters/psg.parquet episodes.parquet"
    );
}

#[test]
fn a_column_is_named_after_its_field_and_looked_up_checked() {
    assert_eq!(StepRow::COLUMNS[1], "step");
    assert_eq!(column::<ImageRow>("image_id"), "image_id");
    let missing = std::panic::catch_unwind(|| column::<ImageRow>("imageid"));
    assert!(missing.is_err());
}
