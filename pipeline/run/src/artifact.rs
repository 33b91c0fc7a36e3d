//! Reading and writing a run's artifacts, with the one error every stage's own error
//! embeds: a table (typed rows through its `table!` declaration), a JSON file, any
//! other file. Each failure names the file, and its class (the exit code) is decided
//! here once: what is missing or malformed is bad input, what cannot be written is
//! internal.

use std::path::{Path, PathBuf};

use unbolt_schemas::{Table, TableIoError};

use crate::layout::Artifact;
use crate::protocol::{Classify, Failure};
use crate::{RunError, StageContext};

/// Reading or writing an artifact failed; names the file.
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    /// The run directory: a missing input, the staging area.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A table that cannot be read: missing, unreadable or not of its schema.
    #[error(transparent)]
    ReadTable(#[from] TableIoError),
    /// A table that could not be written (or rows that do not fit it, a bug).
    #[error(transparent)]
    WriteTable(TableIoError),
    /// A file that could not be read.
    #[error("reading {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A file that could not be written.
    #[error("writing {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file that is not what it should be.
    #[error("{}: not the expected JSON", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// A value that cannot be written as JSON (a bug).
    #[error("{}: cannot be written as JSON", path.display())]
    Serialise {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

impl ArtifactError {
    /// The error for a file at `path` that could not be read.
    pub fn read(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Read { path, source }
    }

    /// The error for a file at `path` that could not be written.
    pub fn write(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Write { path, source }
    }
}

/// The `From` conversions that let `?` turn the run directory's and a table read's
/// errors into a crate's error through its `Artifact(ArtifactError)` variant:
/// `unbolt_run::artifact_sources!(SymbolsError);`.
#[macro_export]
macro_rules! artifact_sources {
    ($error:ty) => {
        impl From<$crate::RunError> for $error {
            fn from(e: $crate::RunError) -> Self {
                Self::Artifact(e.into())
            }
        }

        impl From<$crate::TableIoError> for $error {
            fn from(e: $crate::TableIoError) -> Self {
                Self::Artifact(e.into())
            }
        }
    };
}

impl Classify for ArtifactError {
    fn failure(&self) -> Failure {
        match self {
            Self::Run(e) => e.failure(),
            Self::ReadTable(e) => e.failure(),
            Self::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                Failure::BadInput
            }
            Self::Json { .. } => Failure::BadInput,
            Self::Read { .. }
            | Self::WriteTable(_)
            | Self::Write { .. }
            | Self::Serialise { .. } => Failure::Internal,
        }
    }
}

/// Reads a whole table (a file or a directory of parts) at `path` into rows.
pub fn read_table<T: Table>(path: &Path) -> Result<Vec<T>, ArtifactError> {
    Ok(unbolt_schemas::read_rows::<T>(path)?)
}

/// Writes `rows` as the whole table file at `path`.
pub fn write_table<T: Table>(
    path: &Path,
    rows: &[T],
    shape: T::Shape,
) -> Result<(), ArtifactError> {
    write_table_with_metadata(path, rows, shape, &[])
}

/// Writes `rows` as the whole table file at `path`, with `metadata` (key, value) added
/// to the schema's own.
pub fn write_table_with_metadata<T: Table>(
    path: &Path,
    rows: &[T],
    shape: T::Shape,
    metadata: &[(&str, String)],
) -> Result<(), ArtifactError> {
    unbolt_schemas::write_rows_with_metadata(path, rows, shape, metadata)
        .map_err(ArtifactError::WriteTable)
}

/// Reads the JSON file at `path`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ArtifactError> {
    let bytes = std::fs::read(path).map_err(ArtifactError::read(path))?;
    serde_json::from_slice(&bytes).map_err(|source| ArtifactError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `value` as pretty JSON to `path` (a stage output in its staging area).
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), ArtifactError> {
    let json = serde_json::to_vec_pretty(value).map_err(|source| ArtifactError::Serialise {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(path, json).map_err(ArtifactError::write(path))
}

/// A table artifact must be declared at its table's path.
fn check_table<T: Table>(table: Artifact) {
    assert_eq!(
        table.path,
        T::PATH,
        "{} is not the path of the table {}",
        table.path,
        T::PATH
    );
}

impl StageContext {
    /// Writes `rows` as the table `table` (an artifact whose path is its table's) of
    /// this stage's outputs.
    pub fn write_rows<T: Table>(
        &self,
        table: Artifact,
        rows: &[T],
        shape: T::Shape,
    ) -> Result<(), ArtifactError> {
        check_table::<T>(table);
        write_table(&self.output(table.path)?, rows, shape)
    }

    /// Reads the table `table`, an input of this stage, into rows.
    pub fn read_rows<T: Table>(&self, table: Artifact) -> Result<Vec<T>, ArtifactError> {
        check_table::<T>(table);
        read_table(&self.input(table.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_schemas::SweepTableRow;

    fn row(k: u32) -> SweepTableRow {
        SweepTableRow {
            k,
            inertia: 1.0,
            incorrect: 0,
            incorrect_rate: 0.0,
            transition_entropy_bits: 0.5,
        }
    }

    #[test]
    fn a_table_written_is_read_back_and_a_missing_one_is_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sweep.parquet");
        write_table(&path, &[row(2), row(3)], ()).unwrap();
        assert_eq!(
            read_table::<SweepTableRow>(&path).unwrap(),
            [row(2), row(3)]
        );
        let missing = read_table::<SweepTableRow>(&dir.path().join("none.parquet")).unwrap_err();
        assert_eq!(missing.failure(), Failure::BadInput, "{missing}");
        assert!(missing.to_string().contains("none.parquet"), "{missing}");
    }

    #[test]
    fn json_that_is_not_the_expected_type_is_bad_input_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.json");
        write_json(&path, &serde_json::json!({"a": 1})).unwrap();
        let err = read_json::<Vec<u32>>(&path).unwrap_err();
        assert_eq!(err.failure(), Failure::BadInput);
        assert!(err.to_string().contains("x.json"), "{err}");
        let unwritable = write_json(&dir.path().join("no/such/dir.json"), &1).unwrap_err();
        assert_eq!(unwritable.failure(), Failure::Internal);
    }

    #[test]
    #[should_panic(expected = "is not the path of the table")]
    fn a_table_is_only_read_from_its_own_artifact() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = StageContext::for_tests(dir.path());
        let _ = ctx.read_rows::<SweepTableRow>(crate::layout::PSG);
    }
}
