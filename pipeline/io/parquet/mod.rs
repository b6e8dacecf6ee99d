//! Parquet files from [`TableSpec`](crate::common::columns::TableSpec)s, with the arrow-rs
//! `parquet` crate.
//!
//! Every file carries, in its Arrow schema, each column's `unit` and `description` as field
//! metadata (pyarrow and polars read them back), and in its key-value metadata the table
//! name and contract version, the units map, and the provenance the stage supplies. Files
//! are written atomically and deterministically (the same rows give the same bytes,
//! whatever the threads).
//!
//! - `arrays.rs` — our typed columns to Arrow arrays and back (strings travel as
//!   dictionaries: one hash per distinct value, not per row).
//! - `write.rs` — the writer: each column's encoding and compression from its spec's
//!   [`Storage`](crate::common::columns::Storage); row groups encoded on any thread
//!   ([`write::RowGroupEncoder`]) and appended in order, so a stage encodes its chunks in
//!   parallel.
//! - `read.rs` — the reader: projected columns, one row group or all, labels without a
//!   string per row.
//! - `split.rs` — the reader's own decoding of the byte-stream split float columns (the
//!   crate's is a byte at a time).
//! - `error.rs` — errors naming the file.

pub mod arrays;
pub mod error;
pub mod read;
pub mod split;
pub mod write;
