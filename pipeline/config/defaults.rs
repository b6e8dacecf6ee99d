//! serde defaults that several stages' keys share (the raw types' `#[serde(default = …)]`).

/// `true`.
pub fn yes() -> bool {
    true
}
