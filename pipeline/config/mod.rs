//! Loading a study: YAML text → spanned tree → schema check (every structural problem at
//! once) → raw serde types → semantic validation (every remaining problem at once) →
//! the validated [`Study`]. Each problem carries file, line, column and YAML path.
//!
//! Two layers, as in STYLE.md: [`raw`] describes the file and generates its JSON Schema
//! (the `stages` block is [`stages`], composed of each stage's own `STAGE/config.rs`);
//! [`validate`] checks it ([`tracker`], [`object`], [`paths`], [`variants`]) into the
//! validated types of [`study`] the stages take. The YAML library is confined to [`yaml`];
//! [`problem`] is what every check reports.
//!
//! Files: [`load`] (the whole path, and the embedded default study), [`yaml`], [`raw`],
//! [`stages`], [`schema_check`], [`validate`] with [`tracker`], [`object`], [`paths`] and
//! [`variants`], [`study`] (the validated types), [`problem`], [`defaults`].

pub mod defaults;
pub mod load;
pub mod object;
pub mod paths;
pub mod problem;
pub mod raw;
pub mod schema_check;
pub mod stages;
pub mod study;
pub mod tracker;
pub mod validate;
pub mod variants;
pub mod yaml;

#[cfg(test)]
mod properties;
