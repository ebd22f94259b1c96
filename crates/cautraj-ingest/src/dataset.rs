//! One entry point for every supported dataset: a [`Dataset`] names a reader and its input
//! (`highd:DIR`, `citysim:DIR`, `ngsim:FILE[@LOCATION,…]`, `exid:DIR`), splits into
//! [`DatasetUnit`]s (one file or file group each, for progress bars and parallel reading)
//! and reads them into road-frame [`Recording`]s at 5 Hz.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cautraj_core::{Recording, SourceError, SourceUnit, TrajectorySource};
use rayon::prelude::*;

use crate::citysim::{CitysimOptions, discover_citysim, read_citysim};
use crate::error::IngestError;
use crate::exid::{ExidFiles, discover_exid, read_exid};
use crate::highd::{HighdFiles, HighdSource, read_recording};
use crate::ngsim::{NgsimOptions, NgsimSource, read_ngsim};

/// A dataset and where it lives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dataset {
    /// A highD folder (`XX_recordingMeta.csv`, `XX_tracksMeta.csv`, `XX_tracks.csv`).
    Highd(PathBuf),
    /// A folder of CitySim CSV files (or its `Trajectories/` subfolder).
    Citysim(PathBuf),
    /// An NGSIM file (combined CSV or 18-column `.txt`), or a folder of them, and the
    /// locations of the combined CSV to read (empty: every freeway location; see
    /// [`NgsimOptions::locations`]).
    Ngsim(PathBuf, Vec<String>),
    /// An exiD folder (or its `data/` subfolder).
    Exid(PathBuf),
}

impl Dataset {
    /// Parses `highd:DIR`, `citysim:DIR`, `ngsim:FILE` or `exid:DIR` (names case-insensitive).
    /// `ngsim:FILE@us-101,i-80` selects locations of the combined CSV: the text after the
    /// last `@` of the path, when it holds no path separator.
    pub fn parse(spec: &str) -> Result<Self, IngestError> {
        let bad = |message: &str| IngestError::BadSpec {
            spec: spec.to_string(),
            message: message.to_string(),
        };
        let (kind, path) = spec
            .split_once(':')
            .ok_or_else(|| bad("expected highd:DIR, citysim:DIR, ngsim:FILE or exid:DIR"))?;
        if path.is_empty() {
            return Err(bad("empty path"));
        }
        let p = PathBuf::from(path);
        match kind.to_ascii_lowercase().as_str() {
            "highd" => Ok(Dataset::Highd(p)),
            "citysim" => Ok(Dataset::Citysim(p)),
            "ngsim" => {
                let (file, locations) = match path.rsplit_once('@') {
                    Some((file, locs)) if !locs.contains(['/', '\\']) => {
                        let locs: Vec<String> = locs
                            .split(',')
                            .map(|l| l.trim().to_string())
                            .filter(|l| !l.is_empty())
                            .collect();
                        if file.is_empty() || locs.is_empty() {
                            return Err(bad("expected ngsim:FILE@LOCATION[,LOCATION…]"));
                        }
                        (PathBuf::from(file), locs)
                    }
                    _ => (p, Vec::new()),
                };
                Ok(Dataset::Ngsim(file, locations))
            }
            "exid" => Ok(Dataset::Exid(p)),
            _ => Err(bad("unknown dataset (highd, citysim, ngsim, exid)")),
        }
    }
    /// The `source` name its recordings carry (`highd`, `citysim`, `ngsim`, `exid`).
    pub fn name(&self) -> &'static str {
        match self {
            Dataset::Highd(_) => "highd",
            Dataset::Citysim(_) => "citysim",
            Dataset::Ngsim(..) => "ngsim",
            Dataset::Exid(_) => "exid",
        }
    }
    pub fn path(&self) -> &Path {
        match self {
            Dataset::Highd(p) | Dataset::Citysim(p) | Dataset::Ngsim(p, _) | Dataset::Exid(p) => p,
        }
    }
    /// The units to read, in order; `recordings` restricts highD, CitySim and exiD to those
    /// recording ids (NGSIM files are not filtered).
    pub fn units(&self, recordings: Option<&[u32]>) -> Result<Vec<DatasetUnit>, IngestError> {
        let keep = |id: u32| recordings.is_none_or(|r| r.contains(&id));
        Ok(match self {
            Dataset::Highd(dir) => HighdSource {
                dir: dir.clone(),
                recordings: recordings.map(<[u32]>::to_vec),
            }
            .files()?
            .into_iter()
            .map(DatasetUnit::Highd)
            .collect(),
            Dataset::Citysim(dir) => discover_citysim(dir)?
                .into_iter()
                .enumerate()
                .map(|(k, p)| DatasetUnit::Citysim(k as u32 + 1, p))
                .filter(|u| matches!(u, DatasetUnit::Citysim(id, _) if keep(*id)))
                .collect(),
            Dataset::Ngsim(p, locations) => NgsimSource::new(p)
                .files()?
                .into_iter()
                .enumerate()
                .map(|(k, p)| DatasetUnit::Ngsim(1000 * k as u32 + 1, p, locations.clone()))
                .collect(),
            Dataset::Exid(dir) => discover_exid(dir)?
                .into_iter()
                .filter(|f| keep(f.id))
                .map(DatasetUnit::Exid)
                .collect(),
        })
    }
    /// Reads every unit (in parallel), recordings in unit order.
    pub fn read_all(&self) -> Result<Vec<Recording>, IngestError> {
        let units = self.units(None)?;
        let parts: Vec<Vec<Recording>> = units
            .par_iter()
            .map(DatasetUnit::read)
            .collect::<Result<_, _>>()?;
        Ok(parts.into_iter().flatten().collect())
    }
}

impl std::str::FromStr for Dataset {
    type Err = IngestError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Dataset::parse(s)
    }
}

impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.name(), self.path().display())?;
        match self {
            Dataset::Ngsim(_, locations) if !locations.is_empty() => {
                write!(f, "@{}", locations.join(","))
            }
            _ => Ok(()),
        }
    }
}

impl TrajectorySource for Dataset {
    fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
        self.read_all().map_err(SourceError::from)
    }
    fn name(&self) -> &str {
        Dataset::name(self)
    }
    fn describe(&self) -> String {
        self.to_string()
    }
    /// One part per file ([`Dataset::units`]).
    fn units(
        &self,
        recordings: Option<&[u32]>,
    ) -> Result<Vec<Box<dyn SourceUnit + '_>>, SourceError> {
        Ok(Dataset::units(self, recordings)?
            .into_iter()
            .map(|u| Box::new(u) as Box<dyn SourceUnit>)
            .collect())
    }
}

impl SourceUnit for DatasetUnit {
    fn label(&self) -> String {
        DatasetUnit::label(self)
    }
    fn read(&self) -> Result<Vec<Recording>, SourceError> {
        DatasetUnit::read(self).map_err(SourceError::from)
    }
}

/// Opens a data set from the path part of a `kind:PATH` spec.
pub type Opener = Box<dyn Fn(&str) -> Result<Arc<dyn TrajectorySource>, IngestError> + Send + Sync>;

/// The data formats a `kind:PATH` spec (the command line's `--data`) can name: `highd`,
/// `citysim`, `ngsim` and `exid` by default ([`Dataset`]); a program adds its own with
/// [`Formats::register`], and everything downstream reads it through
/// [`TrajectorySource`].
pub struct Formats {
    entries: Vec<(String, Opener)>,
}

impl Default for Formats {
    fn default() -> Self {
        let mut f = Self {
            entries: Vec::new(),
        };
        for kind in ["highd", "citysim", "ngsim", "exid"] {
            f.register(kind, move |path| {
                Ok(Arc::new(Dataset::parse(&format!("{kind}:{path}"))?)
                    as Arc<dyn TrajectorySource>)
            });
        }
        f
    }
}

impl Formats {
    /// Registers `kind` (case-insensitive; replaces a kind of the same name): `open` gets
    /// the text after `kind:`.
    pub fn register(
        &mut self,
        kind: &str,
        open: impl Fn(&str) -> Result<Arc<dyn TrajectorySource>, IngestError> + Send + Sync + 'static,
    ) {
        let kind = kind.to_ascii_lowercase();
        self.entries.retain(|(k, _)| *k != kind);
        self.entries.push((kind, Box::new(open)));
    }
    /// The registered kinds, in registration order.
    pub fn kinds(&self) -> Vec<&str> {
        self.entries.iter().map(|(k, _)| k.as_str()).collect()
    }
    /// Opens `kind:PATH` with the kind's opener.
    pub fn open(&self, spec: &str) -> Result<Arc<dyn TrajectorySource>, IngestError> {
        let bad = |message: String| IngestError::BadSpec {
            spec: spec.to_string(),
            message,
        };
        let expected = || {
            self.kinds()
                .iter()
                .map(|k| format!("{k}:PATH"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (kind, path) = spec
            .split_once(':')
            .ok_or_else(|| bad(format!("expected one of {}", expected())))?;
        let kind = kind.to_ascii_lowercase();
        let (_, open) = self
            .entries
            .iter()
            .find(|(k, _)| *k == kind)
            .ok_or_else(|| {
                bad(format!(
                    "unknown kind `{kind}`: expected one of {}",
                    expected()
                ))
            })?;
        open(path)
    }
}

/// One readable piece of a dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DatasetUnit {
    Highd(HighdFiles),
    /// Recording id and CSV file.
    Citysim(u32, PathBuf),
    /// Id of the file's first recording (`1000 k + 1` for the `k`-th file, 0-based; one
    /// recording per location and period follows), the file and the selected locations
    /// (empty: every freeway location).
    Ngsim(u32, PathBuf, Vec<String>),
    Exid(ExidFiles),
}

impl DatasetUnit {
    /// A short label (the main file's name).
    pub fn label(&self) -> String {
        let p: &Path = match self {
            DatasetUnit::Highd(f) => &f.tracks,
            DatasetUnit::Citysim(_, p) | DatasetUnit::Ngsim(_, p, _) => p,
            DatasetUnit::Exid(f) => &f.tracks,
        };
        p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }
    /// Reads the unit with the default reader options.
    pub fn read(&self) -> Result<Vec<Recording>, IngestError> {
        match self {
            DatasetUnit::Highd(f) => Ok(vec![read_recording(f)?]),
            DatasetUnit::Citysim(id, p) => {
                Ok(vec![read_citysim(p, *id, &CitysimOptions::default())?])
            }
            DatasetUnit::Ngsim(id, p, locations) => read_ngsim(
                p,
                *id,
                &NgsimOptions {
                    locations: locations.clone(),
                    ..NgsimOptions::default()
                },
            ),
            DatasetUnit::Exid(f) => Ok(vec![read_exid(f)?]),
        }
    }
}

/// The three files of a numbered highD / levelX recording, as `XX_<suffix>.csv`.
pub(crate) const RECORDING_FILE_SUFFIXES: [&str; 3] = ["recordingMeta", "tracksMeta", "tracks"];

/// Ids of the numbered recordings in `dir` (files `XX_recordingMeta.csv`,
/// `XX_tracksMeta.csv`, `XX_tracks.csv`), sorted: every id with at least one of the three
/// files. A recording with only some of them is an error that names the missing files
/// (`recording 01: 01_tracks.csv not found in DIR`), so a half-copied folder is not
/// silently read without it. `wanted` restricts the check to those ids.
pub(crate) fn numbered_recordings(
    dir: &Path,
    wanted: Option<&[u32]>,
) -> Result<Vec<u32>, IngestError> {
    let entries = std::fs::read_dir(dir).map_err(|source| IngestError::Io {
        file: dir.to_path_buf(),
        source,
    })?;
    let mut ids: Vec<u32> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name();
            let stem = name.to_str()?.strip_suffix(".csv")?;
            let (num, suffix) = stem.split_once('_')?;
            RECORDING_FILE_SUFFIXES
                .contains(&suffix)
                .then(|| num.parse::<u32>().ok())
                .flatten()
        })
        .collect();
    if let Some(w) = wanted {
        ids.extend_from_slice(w);
        ids.retain(|id| w.contains(id));
    }
    ids.sort_unstable();
    ids.dedup();
    for &id in &ids {
        let missing: Vec<String> = RECORDING_FILE_SUFFIXES
            .iter()
            .map(|s| format!("{id:02}_{s}.csv"))
            .filter(|f| !dir.join(f).is_file())
            .collect();
        if !missing.is_empty() {
            return Err(IngestError::MissingRecordingFiles {
                dir: dir.to_path_buf(),
                recording: format!("{id:02}"),
                missing,
            });
        }
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(
            Dataset::parse("citysim:/data/cs").unwrap(),
            Dataset::Citysim("/data/cs".into())
        );
        assert_eq!(
            "NGSIM:a.csv".parse::<Dataset>().unwrap(),
            Dataset::Ngsim("a.csv".into(), Vec::new())
        );
        let d = Dataset::parse("ngsim:/data/ngsim.csv@us-101, i-80").unwrap();
        assert_eq!(
            d,
            Dataset::Ngsim(
                "/data/ngsim.csv".into(),
                vec!["us-101".into(), "i-80".into()]
            )
        );
        assert_eq!(d.to_string(), "ngsim:/data/ngsim.csv@us-101,i-80");
        // an `@` inside the path is part of the path
        assert_eq!(
            Dataset::parse("ngsim:/data/a@b/ngsim.csv").unwrap(),
            Dataset::Ngsim("/data/a@b/ngsim.csv".into(), Vec::new())
        );
        assert_eq!(Dataset::parse("exid:x").unwrap().to_string(), "exid:x");
        assert_eq!(Dataset::parse("highd:x").unwrap().name(), "highd");
        for bad in ["sim", "foo:bar", "highd:", "ngsim:a.csv@", "ngsim:@us-101"] {
            assert!(matches!(
                Dataset::parse(bad),
                Err(IngestError::BadSpec { .. })
            ));
        }
    }

    #[test]
    fn formats_open_the_builtin_kinds_and_registered_ones() {
        let mut f = Formats::default();
        assert_eq!(f.kinds(), ["highd", "citysim", "ngsim", "exid"]);
        let d = f.open("HighD:/data/h").unwrap();
        assert_eq!(
            (d.name(), d.describe().as_str()),
            ("highd", "highd:/data/h")
        );
        let e = f
            .open("mine:/x")
            .err()
            .expect("not registered yet")
            .to_string();
        assert!(
            e.contains("unknown kind `mine`") && e.contains("exid:PATH"),
            "{e}"
        );
        assert!(f.open("no colon").is_err());
        // a program's own format, read through the trait like the built-in ones
        struct Mine(String);
        impl TrajectorySource for Mine {
            fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
                Err(SourceError::File {
                    file: self.0.clone(),
                    message: "empty".into(),
                })
            }
            fn name(&self) -> &str {
                "mine"
            }
        }
        f.register("Mine", |path| Ok(Arc::new(Mine(path.to_string()))));
        let m = f.open("mine:/x").unwrap();
        assert_eq!(m.name(), "mine");
        assert_eq!(m.recordings().unwrap_err().to_string(), "/x: empty");
        assert!(m.units(None).is_err(), "the default split reads the source");
    }

    #[test]
    fn an_incomplete_recording_names_its_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let touch = |name: &str| std::fs::write(dir.path().join(name), "x\n").unwrap();
        assert_eq!(
            numbered_recordings(dir.path(), None).unwrap(),
            Vec::<u32>::new()
        );
        for s in RECORDING_FILE_SUFFIXES {
            touch(&format!("02_{s}.csv"));
        }
        touch("01_recordingMeta.csv");
        touch("01_tracksMeta.csv");
        touch("01_highway.png");
        touch("notes.csv");
        let e = numbered_recordings(dir.path(), None).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "recording 01: 01_tracks.csv not found in {}",
                dir.path().display()
            )
        );
        // only the complete one requested: fine; an absent one: all three missing
        assert_eq!(
            numbered_recordings(dir.path(), Some(&[2])).unwrap(),
            vec![2]
        );
        let e = numbered_recordings(dir.path(), Some(&[2, 7])).unwrap_err();
        assert!(
            e.to_string().starts_with(
                "recording 07: 07_recordingMeta.csv and 07_tracksMeta.csv and 07_tracks.csv not found"
            ),
            "{e}"
        );
        touch("01_tracks.csv");
        assert_eq!(numbered_recordings(dir.path(), None).unwrap(), vec![1, 2]);
    }
}
