//! Writing and reading the Parquet tables (zstd-compressed; one file, or a directory of
//! part files for the large images table).

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::RecordBatch;
use arrow::datatypes::SchemaRef;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use crate::DatasetError;

/// Rows per row group of the images table: a row group is buffered whole before it is
/// written, so this bounds ingest's memory (64 images of 256×256 are 12.6 MB).
pub const IMAGE_ROWS_PER_GROUP: usize = 64;

fn properties(max_row_group_rows: usize) -> WriterProperties {
    WriterProperties::builder()
        .set_max_row_group_row_count(Some(max_row_group_rows.max(1)))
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
    ) -> Result<Self, DatasetError> {
        let file = File::create(path).map_err(|e| DatasetError::io(path, e))?;
        let writer = ArrowWriter::try_new(file, schema, Some(properties(max_row_group_rows)))
            .map_err(|e| DatasetError::parquet(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
        })
    }

    /// Appends a batch.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<(), DatasetError> {
        self.writer
            .write(batch)
            .map_err(|e| DatasetError::parquet(&self.path, e))
    }

    /// Finishes the file.
    pub fn finish(self) -> Result<(), DatasetError> {
        self.writer
            .close()
            .map(|_| ())
            .map_err(|e| DatasetError::parquet(&self.path, e))
    }
}

/// Writes one batch as a whole file.
pub fn write_table(path: &Path, batch: &RecordBatch) -> Result<(), DatasetError> {
    let mut w = TableWriter::create(path, batch.schema(), 1 << 20)?;
    w.write(batch)?;
    w.finish()
}

/// The Parquet files of a table: the file itself, or the sorted `*.parquet` files of a
/// directory.
pub fn table_files(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| DatasetError::io(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .collect();
        files.sort();
        Ok(files)
    } else if path.exists() {
        Ok(vec![path.to_path_buf()])
    } else {
        Err(DatasetError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such table"),
        ))
    }
}

/// Reads every batch of a table (file or directory of parts), calling `each` on each.
pub fn for_each_batch(
    path: &Path,
    mut each: impl FnMut(RecordBatch) -> Result<(), DatasetError>,
) -> Result<(), DatasetError> {
    for file in table_files(path)? {
        let f = File::open(&file).map_err(|e| DatasetError::io(&file, e))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f)
            .and_then(|b| b.with_batch_size(4096).build())
            .map_err(|e| DatasetError::parquet(&file, e))?;
        for batch in reader {
            each(batch.map_err(|e| DatasetError::Arrow {
                path: file.clone(),
                source: e,
            })?)?;
        }
    }
    Ok(())
}

/// Reads a whole table into rows with `from_batch`.
pub fn read_rows<T>(
    path: &Path,
    from_batch: impl Fn(&RecordBatch) -> Result<Vec<T>, unbolt_schemas::TableError>,
) -> Result<Vec<T>, DatasetError> {
    let mut rows = Vec::new();
    for_each_batch(path, |b| {
        rows.extend(from_batch(&b).map_err(|e| DatasetError::Table {
            path: path.to_path_buf(),
            source: e,
        })?);
        Ok(())
    })?;
    Ok(rows)
}
