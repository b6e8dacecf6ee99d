//! Raw input formats: FASTRAK ASCII and binary records, tabular exports, and the source
//! layer that decompresses and hashes files (FORMATS.md sections 1–2).

pub mod diagnostics;
pub mod fastrak;
pub mod fastrak_ascii;
pub mod fastrak_binary;
pub mod fields;
pub mod lines;
pub mod optical;
pub mod output_list;
pub mod records;
pub mod source;
pub mod table;

#[cfg(test)]
mod properties;
