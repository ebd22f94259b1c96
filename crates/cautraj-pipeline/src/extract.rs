//! Lane changes of dataset files: every part (file) of one or several
//! [`TrajectorySource`]s read in parallel and extracted, pooled into one [`Extraction`] per
//! extraction setting.

use cautraj_core::TrajectorySource;
use cautraj_ingest::{ExtractConfig, Extraction, extract_recording};
use rayon::prelude::*;

use crate::{Observer, PipelineError};

/// Offset of the recording ids of the `k`-th occurrence (0-based) of one dataset kind in a
/// pooled extraction: `k · RECORDING_ID_OFFSET`, so that `(source, recording, lcv)` stays
/// unique when, say, two highD folders are pooled.
pub const RECORDING_ID_OFFSET: u32 = 100_000;

/// Reads and extracts every recording of `sources`, pooled (their parts in parallel; the
/// observer counts parts under the stage `files`). Cases keep their source's `source`
/// name; the recording ids of a source kind's ([`TrajectorySource::name`]) repeated
/// occurrences are offset by [`RECORDING_ID_OFFSET`]. Every file is read once and extracted with each config of
/// `cfgs`; the result holds one pooled extraction per config, in order. `recordings`
/// selects recording ids where the format has them.
pub fn extract_sources(
    sources: &[&dyn TrajectorySource],
    recordings: Option<&[u32]>,
    cfgs: &[ExtractConfig],
    observer: &dyn Observer,
) -> Result<Vec<Extraction>, PipelineError> {
    let mut units = Vec::new();
    let mut seen: std::collections::HashMap<String, u32> = Default::default();
    for src in sources {
        let k = seen.entry(src.name().to_string()).or_insert(0);
        let offset = RECORDING_ID_OFFSET * *k;
        *k += 1;
        let us = src.units(recordings).map_err(|e| PipelineError::Input {
            what: src.describe(),
            source: e,
        })?;
        units.extend(us.into_iter().map(|u| (offset, u)));
    }
    if units.is_empty() {
        return Err(PipelineError::Config(
            "no recordings to read (check the recording selection)".into(),
        ));
    }
    observer.start("files", Some(units.len() as u64));
    let parts: Vec<Vec<Extraction>> = units
        .par_iter()
        .map(|(offset, u)| {
            let recs = u.read()?;
            let mut ex = vec![Extraction::default(); cfgs.len()];
            for mut rec in recs {
                rec.id += offset;
                for (e, cfg) in ex.iter_mut().zip(cfgs) {
                    e.merge(extract_recording(&rec, cfg));
                }
            }
            observer.advance(1);
            Ok::<_, cautraj_core::SourceError>(ex)
        })
        .collect::<Result<_, _>>()
        .map_err(PipelineError::Source)?;
    observer.finish();
    let mut all = vec![Extraction::default(); cfgs.len()];
    for p in parts {
        for (a, e) in all.iter_mut().zip(p) {
            a.merge(e);
        }
    }
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cautraj_core::{Recording, SourceError};
    use cautraj_ingest::Dataset;

    fn fixture() -> Dataset {
        Dataset::Highd(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/highd"),
        )
    }

    /// A format of the caller's own: the fixture's recordings, read once, under another
    /// name (the trait's default split, one part).
    struct Mine(Vec<Recording>);
    impl TrajectorySource for Mine {
        fn recordings(&self) -> Result<Vec<Recording>, SourceError> {
            Ok(self.0.clone())
        }
        fn name(&self) -> &str {
            "mine"
        }
    }

    #[test]
    fn any_source_pools_and_repeated_kinds_get_offset_ids() {
        let hd = fixture();
        let cfg = ExtractConfig::default();
        let one = extract_sources(&[&hd], None, std::slice::from_ref(&cfg), &crate::Silent)
            .unwrap()
            .remove(0);
        assert!(!one.lane_changes.is_empty());
        let mine = Mine(hd.recordings().unwrap());
        // highD twice and the custom format once: the second highD is offset, the custom
        // one is a kind of its own and is not
        let all = extract_sources(&[&hd, &hd, &mine], None, &[cfg], &crate::Silent)
            .unwrap()
            .remove(0);
        let n = one.lane_changes.len();
        assert_eq!(all.lane_changes.len(), 3 * n);
        let ids: Vec<u32> = all.lane_changes.iter().map(|lc| lc.id.recording).collect();
        let base: Vec<u32> = one.lane_changes.iter().map(|lc| lc.id.recording).collect();
        let mut expected = base.clone();
        expected.extend(base.iter().map(|r| r + RECORDING_ID_OFFSET));
        expected.extend(base.iter().copied());
        let mut got = ids.clone();
        got.sort_unstable();
        expected.sort_unstable();
        assert_eq!(got, expected);
    }

    #[test]
    fn a_source_that_cannot_be_listed_or_read_is_an_error_naming_it() {
        let missing = Dataset::Highd("/nonexistent/highd".into());
        let e = extract_sources(
            &[&missing],
            None,
            &[ExtractConfig::default()],
            &crate::Silent,
        )
        .unwrap_err();
        assert!(e.to_string().contains("/nonexistent/highd"), "{e}");
        let empty = Mine(Vec::new());
        let e = extract_sources(
            &[&empty],
            Some(&[7]),
            &[ExtractConfig::default()],
            &crate::Silent,
        );
        // one (empty) part: nothing to extract, but no error either
        assert!(e.unwrap()[0].lane_changes.is_empty());
    }
}
