//! Where recordings come from: dataset readers and the simulator.

use thiserror::Error;

use crate::types::Recording;

/// Error of a trajectory source; readers name the file, row and column where they can.
#[derive(Debug, Error)]
pub enum SourceError {
    #[error("{file}: {message}")]
    File { file: String, message: String },
    #[error("{file}, row {row}, column `{column}`: {message}")]
    Cell {
        file: String,
        /// 1-based data row (the header is row 0).
        row: usize,
        column: String,
        message: String,
    },
    #[error("{0}")]
    Other(String),
}

/// A part of a [`TrajectorySource`] that reads on its own (one file, one recording), so
/// that a caller can read the parts in parallel and count its progress in parts.
pub trait SourceUnit: Send + Sync {
    /// A short name of the part for progress and errors (e.g. its file name).
    fn label(&self) -> String;
    /// The part's recordings, in order.
    fn read(&self) -> Result<Vec<Recording>, SourceError>;
}

/// Recordings already read, as one [`SourceUnit`] (the default split of a source that
/// cannot split itself).
#[derive(Debug, Clone, PartialEq)]
pub struct ReadUnit {
    pub label: String,
    pub recordings: Vec<Recording>,
}

impl SourceUnit for ReadUnit {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn read(&self) -> Result<Vec<Recording>, SourceError> {
        Ok(self.recordings.clone())
    }
}

/// Anything that yields recordings in the road frame at 5 Hz (ingest readers, simulator,
/// or a format of the caller's own): the pipeline reads every data set through this trait,
/// so a new format needs only an implementation (and, for the command line's `--data`, a
/// registration with the ingest crate's `Formats`).
pub trait TrajectorySource: Send + Sync {
    /// Every recording, in order.
    fn recordings(&self) -> Result<Vec<Recording>, SourceError>;

    /// The kind of data, as the recordings' `source` name (`highd`, `ngsim`, …). When
    /// several sources are pooled, the repeated occurrences of one name get their
    /// recording ids offset so that cases stay unique. Default: `source`.
    fn name(&self) -> &str {
        "source"
    }

    /// What the data are, for reports (default: [`TrajectorySource::name`]).
    fn describe(&self) -> String {
        self.name().to_string()
    }

    /// The parts to read, in order, each on its own (for parallel reading and progress);
    /// `recordings` keeps only those recording ids (`None`: all). The default reads the
    /// whole source now as one part and filters its recordings by id; a source of several
    /// files returns one part per file.
    fn units(
        &self,
        recordings: Option<&[u32]>,
    ) -> Result<Vec<Box<dyn SourceUnit + '_>>, SourceError> {
        let mut all = self.recordings()?;
        if let Some(ids) = recordings {
            all.retain(|r| ids.contains(&r.id));
        }
        Ok(vec![Box::new(ReadUnit {
            label: self.describe(),
            recordings: all,
        })])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Two;
    impl TrajectorySource for Two {
        fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
            Ok((1..=2)
                .map(|id| Recording {
                    id,
                    source: "test".into(),
                    frame_rate: 5.0,
                    speed_limit: None,
                    carriageways: Vec::new(),
                    tracks: Vec::new(),
                    rows_read: 0,
                    label: id.to_string(),
                })
                .collect())
        }
    }

    #[test]
    fn the_default_split_is_one_part_filtered_by_recording_id() {
        let src: &dyn TrajectorySource = &Two;
        assert_eq!((src.name(), src.describe().as_str()), ("source", "source"));
        let all = src.units(None).unwrap();
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].read().unwrap().len(), 2);
        let one = src.units(Some(&[2])).unwrap();
        let recs = one[0].read().unwrap();
        assert_eq!(recs.iter().map(|r| r.id).collect::<Vec<_>>(), [2]);
        assert_eq!(one[0].label(), "source");
    }
}
