//! Lane changes of dataset files: every file of one or several datasets read in parallel
//! and extracted, pooled into one [`Extraction`] per extraction setting.

use cautraj_ingest::{Dataset, ExtractConfig, Extraction, extract_recording};
use rayon::prelude::*;

use crate::{Observer, PipelineError};

/// Offset of the recording ids of the `k`-th occurrence (0-based) of one dataset kind in a
/// pooled extraction: `k · RECORDING_ID_OFFSET`, so that `(source, recording, lcv)` stays
/// unique when, say, two highD folders are pooled.
pub const RECORDING_ID_OFFSET: u32 = 100_000;

/// Reads and extracts every recording of `datasets`, pooled (in parallel; the observer
/// counts files under the stage `files`). Cases keep their dataset's `source` name; the
/// recording ids of a dataset kind's repeated occurrences are offset by
/// [`RECORDING_ID_OFFSET`]. Every file is read once and extracted with each config of
/// `cfgs`; the result holds one pooled extraction per config, in order. `recordings`
/// selects recording ids where the format has them.
pub fn extract_datasets(
    datasets: &[Dataset],
    recordings: Option<&[u32]>,
    cfgs: &[ExtractConfig],
    observer: &dyn Observer,
) -> Result<Vec<Extraction>, PipelineError> {
    let mut units = Vec::new();
    let mut seen: std::collections::HashMap<&'static str, u32> = Default::default();
    for ds in datasets {
        let k = seen.entry(ds.name()).or_insert(0);
        let offset = RECORDING_ID_OFFSET * *k;
        *k += 1;
        let us = ds.units(recordings).map_err(|e| PipelineError::Input {
            what: ds.to_string(),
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
            Ok::<_, cautraj_ingest::IngestError>(ex)
        })
        .collect::<Result<_, _>>()?;
    observer.finish();
    let mut all = vec![Extraction::default(); cfgs.len()];
    for p in parts {
        for (a, e) in all.iter_mut().zip(p) {
            a.merge(e);
        }
    }
    Ok(all)
}
