//! Writing and reading the tables as Parquet (zstd-compressed; one file, or a directory
//! of part files for the large images table), for every stage that reads or writes them.

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::RecordBatch;
use arrow::datatypes::SchemaRef;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use crate::{Table, TableError};

/// A table could not be read or written; names the file.
#[derive(Debug, thiserror::Error)]
pub enum TableIoError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Parquet failed.
    #[error("{}: {source}", .path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// Arrow failed.
    #[error("{}: {source}", .path.display())]
    Arrow {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: arrow::error::ArrowError,
    },
    /// The table's layout is not the expected one.
    #[error("{}: {source}", .path.display())]
    Table {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: TableError,
    },
}

fn io_err(path: &Path, source: std::io::Error) -> TableIoError {
    TableIoError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn parquet_err(path: &Path, source: parquet::errors::ParquetError) -> TableIoError {
    TableIoError::Parquet {
        path: path.to_path_buf(),
        source,
    }
}

/// Rows per row group of the images table: a row group is buffered whole before it is
/// written, so this bounds ingest's memory (64 images of 256×256 are 12.6 MB).
pub const IMAGE_ROWS_PER_GROUP: usize = 64;

/// Writer settings of every table: zstd, row groups of at most `max_row_group_rows`, and
/// for a pixel column (`data`, the images table's) neither a dictionary nor statistics:
/// no two images share their bytes, so the writer would build a dictionary only to drop
/// it, and min/max of pixel blobs help no reader.
fn properties(max_row_group_rows: usize) -> WriterProperties {
    let pixels = ColumnPath::from(crate::table::column::<crate::ImageRow>("data"));
    WriterProperties::builder()
        .set_max_row_group_row_count(Some(max_row_group_rows.max(1)))
        .set_column_dictionary_enabled(pixels.clone(), false)
        .set_column_statistics_enabled(pixels, EnabledStatistics::None)
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .set_created_by(concat!("unbolt ", env!("CARGO_PKG_VERSION")).to_owned())
        .build()
}

/// A Parquet file being written batch by batch.
pub struct TableWriter {
    path: PathBuf,
    writer: ArrowWriter<File>,
}

impl TableWriter {
    /// Creates `path` for tables of `schema`, with row groups of at most
    /// `max_row_group_rows` rows.
    pub fn create(
        path: &Path,
        schema: SchemaRef,
        max_row_group_rows: usize,
    ) -> Result<Self, TableIoError> {
        let file = File::create(path).map_err(|e| io_err(path, e))?;
        let writer = ArrowWriter::try_new(file, schema, Some(properties(max_row_group_rows)))
            .map_err(|e| parquet_err(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
        })
    }

    /// Appends a batch.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<(), TableIoError> {
        self.writer
            .write(batch)
            .map_err(|e| parquet_err(&self.path, e))
    }

    /// Finishes the file.
    pub fn finish(self) -> Result<(), TableIoError> {
        self.writer
            .close()
            .map(|_| ())
            .map_err(|e| parquet_err(&self.path, e))
    }
}

/// Writes one batch as a whole file.
pub fn write_table(path: &Path, batch: &RecordBatch) -> Result<(), TableIoError> {
    let mut w = TableWriter::create(path, batch.schema(), 1 << 20)?;
    w.write(batch)?;
    w.finish()
}

/// The Parquet files of a table: the file itself, or the sorted `*.parquet` files of a
/// directory.
pub fn table_files(path: &Path) -> Result<Vec<PathBuf>, TableIoError> {
    if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| io_err(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .collect();
        files.sort();
        Ok(files)
    } else if path.exists() {
        Ok(vec![path.to_path_buf()])
    } else {
        Err(io_err(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such table"),
        ))
    }
}

/// Reads every batch of a table (file or directory of parts), calling `each` on each.
pub fn for_each_batch<E: From<TableIoError>>(
    path: &Path,
    mut each: impl FnMut(RecordBatch) -> Result<(), E>,
) -> Result<(), E> {
    for file in table_files(path)? {
        let f = File::open(&file).map_err(|e| io_err(&file, e))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f)
            .and_then(|b| b.with_batch_size(4096).build())
            .map_err(|e| parquet_err(&file, e))?;
        for batch in reader {
            let batch = batch.map_err(|e| TableIoError::Arrow {
                path: file.clone(),
                source: e,
            })?;
            each(batch)?;
        }
    }
    Ok(())
}

/// One row group of a table's file: what can be read on its own. It keeps its file's
/// parsed footer, so reading group after group does not parse the footer again each time.
#[derive(Debug, Clone)]
pub struct RowGroup {
    /// The Parquet file.
    pub file: PathBuf,
    /// Its index in the file.
    pub index: usize,
    /// Its rows.
    pub rows: usize,
    /// The file's footer (shared by its groups).
    metadata: ArrowReaderMetadata,
}

/// The row groups of a table (file or directory of parts), in reading order, from the
/// files' footers alone.
pub fn row_groups(path: &Path) -> Result<Vec<RowGroup>, TableIoError> {
    let mut groups = Vec::new();
    for file in table_files(path)? {
        let f = File::open(&file).map_err(|e| io_err(&file, e))?;
        let metadata = ArrowReaderMetadata::load(&f, ArrowReaderOptions::default())
            .map_err(|e| parquet_err(&file, e))?;
        for (index, g) in metadata.metadata().row_groups().iter().enumerate() {
            groups.push(RowGroup {
                file: file.clone(),
                index,
                rows: usize::try_from(g.num_rows()).unwrap_or(0),
                metadata: metadata.clone(),
            });
        }
    }
    Ok(groups)
}

/// Reads the rows of one row group.
pub fn read_row_group<T: Table>(group: &RowGroup) -> Result<Vec<T>, TableIoError> {
    let file = &group.file;
    let f = File::open(file).map_err(|e| io_err(file, e))?;
    let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(f, group.metadata.clone())
        .with_row_groups(vec![group.index])
        .with_batch_size(group.rows.max(1))
        .build()
        .map_err(|e| parquet_err(file, e))?;
    let mut rows = Vec::with_capacity(group.rows);
    for batch in reader {
        let batch = batch.map_err(|e| TableIoError::Arrow {
            path: file.clone(),
            source: e,
        })?;
        rows.extend(T::from_batch(&batch).map_err(|e| TableIoError::Table {
            path: file.clone(),
            source: e,
        })?);
    }
    Ok(rows)
}

/// Reads a whole table (file or directory of parts) into rows.
pub fn read_rows<T: Table>(path: &Path) -> Result<Vec<T>, TableIoError> {
    let mut rows = Vec::new();
    for_each_batch(path, |b| -> Result<(), TableIoError> {
        rows.extend(T::from_batch(&b).map_err(|e| TableIoError::Table {
            path: path.to_path_buf(),
            source: e,
        })?);
        Ok(())
    })?;
    Ok(rows)
}

/// Writes rows as a whole table file.
pub fn write_rows<T: Table>(path: &Path, rows: &[T], shape: T::Shape) -> Result<(), TableIoError> {
    write_rows_with_metadata(path, rows, shape, &[])
}

/// Writes rows as a whole table file, with `metadata` (key, value) added to the
/// schema's own.
pub fn write_rows_with_metadata<T: Table>(
    path: &Path,
    rows: &[T],
    shape: T::Shape,
    metadata: &[(&str, String)],
) -> Result<(), TableIoError> {
    let mut batch = T::to_batch(rows, shape).map_err(|e| TableIoError::Table {
        path: path.to_path_buf(),
        source: e,
    })?;
    if !metadata.is_empty() {
        let mut all = batch.schema().metadata().clone();
        all.extend(metadata.iter().map(|(k, v)| ((*k).to_owned(), v.clone())));
        let schema = std::sync::Arc::new(batch.schema().as_ref().clone().with_metadata(all));
        batch = batch
            .with_schema(schema)
            .map_err(|source| TableIoError::Arrow {
                path: path.to_path_buf(),
                source,
            })?;
    }
    write_table(path, &batch)
}
