//! One file's part of `dataset/images`: images are written a row group at a time, so at
//! most [`IMAGE_ROWS_PER_GROUP`] of them wait in memory. A part with no path (a dry run,
//! as `inspect` makes) builds each batch as the written part would and then drops it.

use std::path::{Path, PathBuf};

use unbolt_schemas::{IMAGE_ROWS_PER_GROUP, ImageRow, Table, TableWriter};

use unbolt_run::ArtifactError;

use crate::DatasetError;

/// Writes `dataset/images/part-NNNN.parquet`, or nothing.
pub(crate) struct ImagePart {
    path: PathBuf,
    writer: Option<TableWriter>,
    pending: Vec<ImageRow>,
}

impl ImagePart {
    /// Creates the part at `path`; `None`: a part that writes nothing.
    pub(crate) fn create(path: Option<&Path>) -> Result<Self, DatasetError> {
        let writer = path
            .map(|p| TableWriter::create(p, ImageRow::schema(()), IMAGE_ROWS_PER_GROUP))
            .transpose()
            .map_err(ArtifactError::WriteTable)?;
        Ok(Self {
            path: path.map_or_else(|| PathBuf::from("(dry run)"), Path::to_path_buf),
            writer,
            pending: Vec::new(),
        })
    }

    /// Adds an episode's images; writes a row group once enough are waiting.
    pub(crate) fn push(&mut self, images: Vec<ImageRow>) -> Result<(), DatasetError> {
        self.pending.extend(images);
        if self.pending.len() >= IMAGE_ROWS_PER_GROUP {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes what is waiting and closes the file.
    pub(crate) fn finish(mut self) -> Result<(), DatasetError> {
        if !self.pending.is_empty() {
            self.flush()?;
        }
        match self.writer {
            Some(writer) => Ok(writer.finish().map_err(ArtifactError::WriteTable)?),
            None => Ok(()),
        }
    }

    fn flush(&mut self) -> Result<(), DatasetError> {
        let batch = ImageRow::to_batch(&self.pending, ()).map_err(|source| {
            ArtifactError::WriteTable(unbolt_schemas::TableIoError::Table {
                path: self.path.clone(),
                source,
            })
        })?;
        if let Some(writer) = &mut self.writer {
            writer.write(&batch).map_err(ArtifactError::WriteTable)?;
        }
        self.pending.clear();
        Ok(())
    }
}
