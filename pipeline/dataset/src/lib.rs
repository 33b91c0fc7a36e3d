//! MCAP-to-Parquet ingest, pair relations and the dataset audit.
