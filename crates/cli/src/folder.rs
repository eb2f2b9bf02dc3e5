//! `experiment.json`: what an experiment folder says about itself.
//!
//! A folder may be resumed with other settings (say, another scene with
//! another budget), so it records *every* configuration whose trials it
//! holds, in the order they were first run; a resume never rewrites the
//! record to claim only the newest one. A merged folder also names the shard
//! folders it came from.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::experiment::Shard;

/// The file's name inside an experiment folder.
pub const FILE: &str = "experiment.json";

/// The program version every configuration and trial row records.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The settings of one `gpomcp experiment` invocation that decide its trials.
/// (`--jobs`, `--verbose` and `--out` do not: they change no outcome.)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    pub program_version: String,
    pub planners: Vec<String>,
    /// The `--scenes` entries, shorthands expanded, in order.
    pub scenes: Vec<String>,
    /// Scene entry -> hash of the scene's content when the run started.
    pub scene_hashes: BTreeMap<String, String>,
    pub trials: usize,
    pub seed: u64,
    pub sims: Option<u64>,
    pub time_ms: Option<u64>,
    pub particles: Option<usize>,
    pub n_odds: Option<usize>,
    pub grid_resolution: Option<f32>,
    pub min_cells_seen: Option<u32>,
    pub perception: String,
    /// The point-cloud pipeline's overrides (`--pipeline-config`), when any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<Value>,
    /// Set in a shard folder (`--shard`): which slice of the trials it holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl Configuration {
    /// The same configuration without its shard: what every shard of one
    /// experiment shares, and what the merged folder records.
    pub fn unsharded(&self) -> Configuration {
        Configuration {
            shard: None,
            ..self.clone()
        }
    }
}

/// The content of `experiment.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ExperimentFile {
    /// Every configuration whose trials the folder holds, first run first.
    /// Kept as JSON so that records of older versions survive unchanged.
    pub configurations: Vec<Value>,
    /// In a merged folder: the shard folders it was merged from.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<String>,
}

impl ExperimentFile {
    /// The configurations this version can read (older records are skipped).
    pub fn parsed(&self) -> Vec<Configuration> {
        self.configurations
            .iter()
            .filter_map(|v| serde_json::from_value(v.clone()).ok())
            .collect()
    }
}

/// What reading `experiment.json` found.
pub enum Record {
    Missing,
    Read(ExperimentFile),
    /// Not JSON of a known shape: the cause.
    Unreadable(String),
}

/// Reads `DIR/experiment.json`. A file of the first version, which held one
/// flat settings object, reads as a record of that one configuration.
pub fn read(dir: &Path) -> anyhow::Result<Record> {
    let path = dir.join(FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Record::Missing),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let value: Value = match serde_json::from_slice(&bytes) {
        Ok(v) => v,
        Err(e) => return Ok(Record::Unreadable(e.to_string())),
    };
    Ok(match value {
        Value::Object(ref m) if m.contains_key("configurations") => {
            match serde_json::from_value(value) {
                Ok(f) => Record::Read(f),
                Err(e) => Record::Unreadable(e.to_string()),
            }
        }
        Value::Object(_) => Record::Read(ExperimentFile {
            configurations: vec![value],
            merged_from: Vec::new(),
        }),
        _ => Record::Unreadable("not a JSON object".into()),
    })
}

/// Adds `config` to the folder's record unless it is there already, and
/// returns warnings. An unreadable record is kept aside (renamed, never
/// deleted) rather than locking the folder.
pub fn record(dir: &Path, config: &Configuration) -> anyhow::Result<Vec<String>> {
    let mut warnings = Vec::new();
    let mut file = match read(dir)? {
        Record::Missing => ExperimentFile::default(),
        Record::Read(f) => f,
        Record::Unreadable(why) => {
            let aside = set_aside(dir)?;
            warnings.push(format!(
                "{} was unreadable ({why}); kept as {} and started a new record",
                dir.join(FILE).display(),
                aside.display()
            ));
            ExperimentFile::default()
        }
    };
    let value = serde_json::to_value(config).context("serialising the configuration")?;
    if !file.configurations.contains(&value) {
        file.configurations.push(value);
        write(dir, &file)?;
    }
    Ok(warnings)
}

/// Renames an unreadable `experiment.json` to `experiment.json.unreadable`.
fn set_aside(dir: &Path) -> anyhow::Result<PathBuf> {
    let from = dir.join(FILE);
    let to = dir.join(format!("{FILE}.unreadable"));
    std::fs::rename(&from, &to)
        .with_context(|| format!("cannot move the unreadable {} aside", from.display()))?;
    Ok(to)
}

/// Writes `DIR/experiment.json` atomically.
pub fn write(dir: &Path, file: &ExperimentFile) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(file).context("serialising experiment.json")?;
    crate::atomic::write(&dir.join(FILE), text.as_bytes())
}

/// The first key (in sorted order) where two configurations differ, with
/// both values as JSON text; `None` when they are equal.
pub fn first_difference(a: &Configuration, b: &Configuration) -> Option<(String, String, String)> {
    let (Ok(Value::Object(a)), Ok(Value::Object(b))) =
        (serde_json::to_value(a), serde_json::to_value(b))
    else {
        return Some(("(unserialisable)".into(), String::new(), String::new()));
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let text = |v: Option<&Value>| v.map_or("(absent)".to_string(), Value::to_string);
    keys.into_iter()
        .find(|k| a.get(*k) != b.get(*k))
        .map(|k| (k.clone(), text(a.get(k)), text(b.get(k))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(sims: u64) -> Configuration {
        Configuration {
            program_version: VERSION.into(),
            planners: vec!["pomcp".into()],
            scenes: vec!["hidden_1".into()],
            scene_hashes: BTreeMap::from([("hidden_1".into(), "abc".into())]),
            trials: 2,
            seed: 0,
            sims: Some(sims),
            time_ms: None,
            particles: None,
            n_odds: None,
            grid_resolution: None,
            min_cells_seen: None,
            perception: "oracle".into(),
            pipeline: None,
            shard: None,
        }
    }

    #[test]
    fn every_configuration_is_recorded_once_and_old_records_survive() {
        let d = std::env::temp_dir().join(format!("gpomcp-folder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        // A record of the first version: one flat object.
        std::fs::write(d.join(FILE), r#"{"planners": ["pomcp"], "sims": 5}"#).unwrap();
        for sims in [100, 120, 100] {
            assert!(record(&d, &config(sims)).unwrap().is_empty());
        }
        let Record::Read(f) = read(&d).unwrap() else {
            panic!("readable")
        };
        assert_eq!(f.configurations.len(), 3);
        assert_eq!(f.configurations[0]["sims"], 5);
        let sims: Vec<Option<u64>> = f.parsed().iter().map(|c| c.sims).collect();
        assert_eq!(sims, [Some(100), Some(120)]);
        // An unreadable record is set aside, not lost.
        std::fs::write(d.join(FILE), b"{\"configurations\": [").unwrap();
        let w = record(&d, &config(7)).unwrap();
        assert!(w[0].contains("unreadable"), "{w:?}");
        assert_eq!(
            std::fs::read(d.join("experiment.json.unreadable")).unwrap(),
            b"{\"configurations\": ["
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_first_difference_names_the_key() {
        assert_eq!(first_difference(&config(1), &config(1)), None);
        assert_eq!(
            first_difference(&config(100), &config(120)),
            Some(("sims".into(), "100".into(), "120".into()))
        );
    }
}
