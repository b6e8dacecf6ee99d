//! Provenance: the `pipeline.*` key–value metadata every output file carries (Parquet
//! key-value metadata), built in one place.
//!
//! Keys are written in the order they are added, so a stage that adds the same keys in
//! the same order writes the same bytes. Nothing time-, host- or path-dependent belongs
//! here (ARCHITECTURE.md, "Outputs depend only on their inputs"): source paths are as the
//! study names them, and a file records the hash of the configuration *subtree* it was
//! made from.

/// The tool's version, as every file records it.
pub const TOOL_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Ordered `pipeline.*` metadata of one output.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Provenance {
    entries: Vec<(String, String)>,
}

/// blake3 of a configuration subtree's canonical JSON (`serde_json`'s compact form).
pub fn config_hash(config: &serde_json::Value) -> String {
    blake3::hash(config.to_string().as_bytes()).to_hex().to_string()
}

impl Provenance {
    /// Metadata that starts with the tool's version (`pipeline.tool_version`).
    pub fn tool() -> Provenance {
        Provenance::default().with("tool_version", TOOL_VERSION)
    }

    /// Adds `pipeline.KEY = value`.
    pub fn with(mut self, key: &str, value: impl Into<String>) -> Provenance {
        self.entries.push((format!("pipeline.{key}"), value.into()));
        self
    }

    /// `pipeline.study`: the study's name.
    pub fn study(self, name: &str) -> Provenance {
        self.with("study", name)
    }

    /// `pipeline.session`: the session's id.
    pub fn session(self, id: &str) -> Provenance {
        self.with("session", id)
    }

    /// `pipeline.stage`: the stage that wrote the file.
    pub fn stage(self, name: &str) -> Provenance {
        self.with("stage", name)
    }

    /// `pipeline.config_hash` of a configuration subtree, then the subtree itself
    /// (`pipeline.config`).
    pub fn config(self, config: &serde_json::Value) -> Provenance {
        let text = config.to_string();
        let hash = blake3::hash(text.as_bytes()).to_hex().to_string();
        self.with("config_hash", hash).with("config", text)
    }

    /// `pipeline.config_hash` alone (files whose subtree is recorded elsewhere).
    pub fn config_hash(self, config: &serde_json::Value) -> Provenance {
        self.with("config_hash", config_hash(config))
    }

    /// The entries, in order.
    pub fn entries(&self) -> &[(String, String)] {
        &self.entries
    }

    /// The value of `pipeline.KEY`, if present.
    pub fn get(&self, key: &str) -> Option<&str> {
        let key = format!("pipeline.{key}");
        self.entries.iter().find(|(k, _)| *k == key).map(|(_, v)| v.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_keep_their_order_and_the_config_is_hashed_as_written() {
        let config = serde_json::json!({"stage": "pairs", "align": "none"});
        let p = Provenance::tool()
            .study("s")
            .session("cal")
            .stage("pairs")
            .config(&config);
        let keys: Vec<&str> = p.entries().iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "pipeline.tool_version",
                "pipeline.study",
                "pipeline.session",
                "pipeline.stage",
                "pipeline.config_hash",
                "pipeline.config"
            ]
        );
        let text = r#"{"align":"none","stage":"pairs"}"#;
        assert_eq!(p.get("config"), Some(text));
        assert_eq!(
            p.get("config_hash"),
            Some(blake3::hash(text.as_bytes()).to_hex().to_string().as_str())
        );
        assert_eq!(p.get("tool_version"), Some(TOOL_VERSION));
        assert_eq!(p.get("missing"), None);
    }
}
