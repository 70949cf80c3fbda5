//! `plant.json`: what a served plant leaves for the launcher, typed on both sides (written by
//! `plant-sim serve`, read by `sil run`), so a figure is named in one place.
use std::path::{Path, PathBuf};

use msgs::folder::run::PLANT as FILE_NAME;
use serde::{Deserialize, Serialize};

use crate::closed_loop::report::Report;
use crate::closed_loop::runlog::live::LiveFigures;
use crate::closed_loop::serve::{ServeStats, TimeMode};

/// One served run, as the plant saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantRecord {
    /// The scenario's name.
    pub scenario: String,
    pub mode: TimeMode,
    /// States the run was to publish (steps + 1: both ends).
    pub steps_planned: u64,
    /// Wall time of the plant loop [s].
    pub wall_s: f64,
    /// What the plant saw; absent when serving stopped with an error.
    pub stats: Option<ServeStats>,
    /// Why serving stopped, when it did not finish.
    pub error: Option<String>,
    /// The run's figures over what was recorded (also after an error).
    pub report: Report,
    /// The run log's file name, when one was written.
    pub mcap: Option<String>,
    /// The live view's figures, when it was served.
    pub live: Option<LiveFigures>,
}

impl PlantRecord {
    /// Writes `dir/plant.json` whole or not at all, never through a link.
    pub fn write(&self, dir: &Path) -> Result<(), RecordWriteError> {
        let path = dir.join(FILE_NAME);
        let text = match serde_json::to_string_pretty(self) {
            Ok(t) => t + "\n",
            Err(e) => {
                return Err(RecordWriteError::Encode {
                    path,
                    error: e.to_string(),
                })
            }
        };
        msgs::file::write_atomic(&path, text.as_bytes())
            .map_err(|e| RecordWriteError::Write { path, error: e })
    }

    /// Reads `dir/plant.json` (with a bound); `Ok(None)` when the plant left none (it was
    /// killed or crashed), an error when the file is there but is not a plant record.
    pub fn read(dir: &Path) -> Result<Option<PlantRecord>, RecordReadError> {
        let p = dir.join(FILE_NAME);
        if std::fs::symlink_metadata(&p).is_err() {
            return Ok(None);
        }
        let text = msgs::file::read_bounded_text(&p, msgs::file::MAX_TEXT_LEN)
            .map_err(RecordReadError::Read)?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|error| RecordReadError::NotARecord { path: p, error })
    }
}

/// Why a `plant.json` that is there could not be read.
#[derive(Debug)]
pub enum RecordReadError {
    /// The file cannot be read, is over the bound or is not text.
    Read(msgs::file::ReadError),
    /// The file is not a plant record (another program's file, or one a plant of another
    /// version wrote).
    NotARecord {
        path: PathBuf,
        error: serde_json::Error,
    },
}

impl std::fmt::Display for RecordReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordReadError::Read(e) => write!(f, "{e}"),
            RecordReadError::NotARecord { path, error } => {
                write!(f, "{} is not a plant record: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for RecordReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RecordReadError::Read(e) => Some(e),
            RecordReadError::NotARecord { error, .. } => Some(error),
        }
    }
}

/// Why `plant.json` could not be written.
#[derive(Debug)]
pub enum RecordWriteError {
    /// The record does not encode as JSON.
    Encode { path: PathBuf, error: String },
    /// The file could not be written.
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl std::fmt::Display for RecordWriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordWriteError::Encode { path, error } => write!(
                f,
                "cannot encode {}: {error} (a figure of the run does not encode; the trace and \
                 run log stand)",
                path.display()
            ),
            RecordWriteError::Write { path, error } => write!(
                f,
                "cannot write {}: {error} (is the run folder writable, with room left?)",
                path.display()
            ),
        }
    }
}

impl std::error::Error for RecordWriteError {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::report::ReportBuilder;

    #[test]
    fn a_record_reads_back_as_written_even_without_a_steady_state() {
        let dir = std::env::temp_dir().join(format!("ttfs-plant-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(PlantRecord::read(&dir).unwrap(), None);
        // An empty report: its steady-state ranges are +-inf, written as null.
        let record = PlantRecord {
            scenario: "deployment".into(),
            mode: TimeMode::Lockstep,
            steps_planned: 10_001,
            wall_s: 0.5,
            stats: Some(ServeStats {
                steps: 10_001,
                missed_commands: 2,
                ..ServeStats::default()
            }),
            error: None,
            report: ReportBuilder::new(10.0, 0.01).finish(),
            mcap: Some(msgs::folder::run::MCAP.into()),
            live: None,
        };
        record.write(&dir).unwrap();
        let text = std::fs::read_to_string(dir.join(FILE_NAME)).unwrap();
        assert!(text.contains("\"ss_min\": null"), "{text}");
        let back = PlantRecord::read(&dir).unwrap().unwrap();
        assert!(!back.report.has_steady_state());
        assert_eq!(back.stats, record.stats);
        back.write(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join(FILE_NAME)).unwrap(), text);
        std::fs::write(dir.join(FILE_NAME), "{\"scenario\": 3}").unwrap();
        let e = PlantRecord::read(&dir).unwrap_err();
        assert!(matches!(e, RecordReadError::NotARecord { .. }), "{e}");
        assert!(e.to_string().contains("is not a plant record"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
