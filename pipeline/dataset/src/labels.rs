//! The labels table of `[ingest.source] kind = "labels"`: for bags with no annotation at
//! all, one row per primitive, in a CSV or Parquet file beside them.
//!
//! Columns (by name, in any order; others are ignored): `bag` (a bag file's stem or a
//! bag directory's name), `episode` (any text or number, unique within its bag),
//! `primitive` (a name the `names` table maps, or the task's own), `start_time_ns` and
//! `end_time_ns` (log time, ns since the epoch), and optionally `symbol`: the symbol the
//! primitive ended in (`s1` after a successful Insert, `s2` after Disassemble), in which
//! case that step observes the symbol instead of an image.

use std::path::Path;

use arrow::array::{Array, Int64Array, StringArray};
use arrow::datatypes::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::DatasetError;

/// One row of a labels table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelRow {
    /// The row's number in the file (1-based, the header not counted), for errors.
    pub row: usize,
    /// The bag.
    pub bag: String,
    /// The episode within the bag.
    pub episode: String,
    /// The primitive's name.
    pub primitive: String,
    /// When it started (ns).
    pub start_time_ns: i64,
    /// When it ended (ns).
    pub end_time_ns: i64,
    /// The symbol it ended in, when given.
    pub symbol: Option<String>,
}

const COLUMNS: [&str; 5] = [
    "bag",
    "episode",
    "primitive",
    "start_time_ns",
    "end_time_ns",
];

/// Reads a labels table; every error names the file (and the row or column).
pub fn read_labels(path: &Path) -> Result<Vec<LabelRow>, DatasetError> {
    let rows = match path.extension().and_then(|x| x.to_str()) {
        Some("csv") => read_csv(path)?,
        Some("parquet") => read_parquet(path)?,
        _ => return Err(bad(path, "a labels table must be a .csv or .parquet file")),
    };
    for r in &rows {
        if r.end_time_ns < r.start_time_ns {
            return Err(bad(
                path,
                format!(
                    "row {}: end_time_ns {} is before start_time_ns {}",
                    r.row, r.end_time_ns, r.start_time_ns
                ),
            ));
        }
    }
    if rows.is_empty() {
        return Err(bad(path, "the labels table has no rows"));
    }
    Ok(rows)
}

fn bad(path: &Path, problem: impl Into<String>) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

fn read_csv(path: &Path) -> Result<Vec<LabelRow>, DatasetError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| bad(path, format!("cannot be read as CSV: {e}")))?;
    let headers = reader
        .headers()
        .map_err(|e| bad(path, format!("has no CSV header: {e}")))?
        .clone();
    let find = |name: &str| headers.iter().position(|h| h == name);
    let mut index = Vec::new();
    for name in COLUMNS {
        index.push(find(name).ok_or_else(|| missing_column(path, name))?);
    }
    let symbol = find("symbol");
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let row = i + 1;
        let record = record.map_err(|e| bad(path, format!("row {row}: {e}")))?;
        let field = |k: usize| record.get(index[k]).unwrap_or("").to_owned();
        let time = |k: usize| -> Result<i64, DatasetError> {
            field(k).parse().map_err(|_| {
                bad(
                    path,
                    format!(
                        "row {row}, column {}: `{}` is not a time in ns",
                        COLUMNS[k],
                        field(k)
                    ),
                )
            })
        };
        rows.push(LabelRow {
            row,
            bag: field(0),
            episode: field(1),
            primitive: field(2),
            start_time_ns: time(3)?,
            end_time_ns: time(4)?,
            symbol: symbol
                .and_then(|s| record.get(s))
                .filter(|s| !s.is_empty())
                .map(str::to_owned),
        });
    }
    Ok(rows)
}

fn missing_column(path: &Path, name: &str) -> DatasetError {
    bad(
        path,
        format!(
            "has no `{name}` column (a labels table needs {}, and may have symbol)",
            COLUMNS.join(", ")
        ),
    )
}

fn read_parquet(path: &Path) -> Result<Vec<LabelRow>, DatasetError> {
    let file = std::fs::File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| bad(path, format!("cannot be read as Parquet: {e}")))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| bad(path, format!("cannot be read as Parquet: {e}")))?;
        let column = |name: &str,
                      ty: &DataType|
         -> Result<Option<std::sync::Arc<dyn Array>>, DatasetError> {
            let Some(col) = batch.column_by_name(name) else {
                return Ok(None);
            };
            arrow::compute::cast(col, ty)
                .map(Some)
                .map_err(|e| bad(path, format!("column {name}: {e}")))
        };
        let need =
            |name: &str, ty: &DataType| column(name, ty)?.ok_or_else(|| missing_column(path, name));
        let text =
            |a: &std::sync::Arc<dyn Array>| a.as_any().downcast_ref::<StringArray>().cloned();
        let int = |a: &std::sync::Arc<dyn Array>| a.as_any().downcast_ref::<Int64Array>().cloned();
        let (bag, episode, primitive) = (
            need("bag", &DataType::Utf8)?,
            need("episode", &DataType::Utf8)?,
            need("primitive", &DataType::Utf8)?,
        );
        let (start, end) = (
            need("start_time_ns", &DataType::Int64)?,
            need("end_time_ns", &DataType::Int64)?,
        );
        let symbol = column("symbol", &DataType::Utf8)?;
        let (Some(bag), Some(episode), Some(primitive), Some(start), Some(end)) = (
            text(&bag),
            text(&episode),
            text(&primitive),
            int(&start),
            int(&end),
        ) else {
            return Err(bad(path, "a column has an unexpected type"));
        };
        let symbol = symbol.as_ref().and_then(text);
        for i in 0..batch.num_rows() {
            let row = rows.len() + 1;
            for (name, nulls) in [
                ("bag", bag.is_null(i)),
                ("episode", episode.is_null(i)),
                ("primitive", primitive.is_null(i)),
                ("start_time_ns", start.is_null(i)),
                ("end_time_ns", end.is_null(i)),
            ] {
                if nulls {
                    return Err(bad(path, format!("row {row}, column {name}: null")));
                }
            }
            rows.push(LabelRow {
                row,
                bag: bag.value(i).to_owned(),
                episode: episode.value(i).to_owned(),
                primitive: primitive.value(i).to_owned(),
                start_time_ns: start.value(i),
                end_time_ns: end.value(i),
                symbol: symbol
                    .as_ref()
                    .filter(|s| !s.is_null(i) && !s.value(i).is_empty())
                    .map(|s| s.value(i).to_owned()),
            });
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_csv_table_reads_with_its_optional_symbol() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("labels.csv");
        std::fs::write(
            &path,
            "episode,bag,primitive,start_time_ns,end_time_ns,symbol,note\n1,run_a,approach,10,20,,x\n1,run_a,insert,30,40,s1,\n",
        )
        .unwrap();
        let rows = read_labels(&path).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].bag, "run_a");
        assert_eq!(rows[0].symbol, None);
        assert_eq!(rows[1].symbol.as_deref(), Some("s1"));
        assert_eq!((rows[1].start_time_ns, rows[1].end_time_ns), (30, 40));
    }

    #[test]
    fn a_bad_table_is_named_with_its_row_or_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("labels.csv");
        for (text, needle) in [
            (
                "bag,episode,primitive,start_time_ns\n",
                "no `end_time_ns` column",
            ),
            (
                "bag,episode,primitive,start_time_ns,end_time_ns\na,1,Mate,5,x\n",
                "row 1, column end_time_ns",
            ),
            (
                "bag,episode,primitive,start_time_ns,end_time_ns\na,1,Mate,5,4\n",
                "before start_time_ns",
            ),
            (
                "bag,episode,primitive,start_time_ns,end_time_ns\n",
                "no rows",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let err = read_labels(&path).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("labels.csv"), "{err}");
        }
        let txt = dir.path().join("labels.txt");
        std::fs::write(&txt, "x").unwrap();
        assert!(
            read_labels(&txt)
                .unwrap_err()
                .to_string()
                .contains(".csv or .parquet")
        );
    }
}
