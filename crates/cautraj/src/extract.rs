//! `cautraj extract`: dataset folders / files (highD, CitySim, NGSIM, exiD; several may be
//! pooled in one run) → lane changes, feature table (with a `source` column), rejection
//! table.

use std::path::PathBuf;

use anyhow::{Result, bail};
use cautraj_ingest::{
    Dataset, ExtractConfig, Extraction, HighdSource, extract_recording, read_recording,
};
use cautraj_risk::{AnyField, FieldKind, InteractionStrength, RiskConfig};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

#[derive(Args, Debug)]
pub struct ExtractArgs {
    /// highD folder with XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv files
    /// (repeatable).
    #[arg(long)]
    pub highd: Vec<PathBuf>,
    /// CitySim folder with one CSV per video, or its parent with `Trajectories/` (repeatable).
    #[arg(long)]
    pub citysim: Vec<PathBuf>,
    /// NGSIM combined CSV or 18-column trajectories-*.txt file, or a folder of them
    /// (repeatable).
    #[arg(long)]
    pub ngsim: Vec<PathBuf>,
    /// NGSIM locations to read from a combined CSV (comma separated: us-101, i-80,
    /// lankershim, peachtree). Default: every freeway location, each its own recording.
    #[arg(long, value_delimiter = ',')]
    pub location: Vec<String>,
    /// exiD folder with XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv (or its
    /// parent with `data/`) (repeatable).
    #[arg(long)]
    pub exid: Vec<PathBuf>,
    /// Only these recording ids (comma separated), e.g. 1,5,7 (highD, CitySim and exiD).
    #[arg(long, value_delimiter = ',')]
    pub recordings: Option<Vec<u32>>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Extraction settings as JSON (fields of ExtractConfig; missing fields take defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Interaction-strength field for the outcome y: gaussian (default) or dsf.
    #[arg(long, default_value = "gaussian")]
    pub field: String,
    /// Risk-model parameters as JSON (fields of cautraj_risk::RiskConfig).
    #[arg(long)]
    pub risk_config: Option<PathBuf>,
    /// Do not draw progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn load_config(path: Option<&PathBuf>) -> Result<ExtractConfig> {
    crate::load_json(path.map(PathBuf::as_path), "extraction config")
}

pub fn progress(len: u64, what: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// Progress bars for the pipeline library's [`cautraj_pipeline::Observer`]: one bar per
/// stage, hidden when quiet.
pub struct Bars {
    quiet: bool,
    bar: std::sync::Mutex<Option<ProgressBar>>,
}

impl Bars {
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            bar: std::sync::Mutex::new(None),
        }
    }
    fn with(&self, f: impl FnOnce(&mut Option<ProgressBar>)) {
        // a panic while drawing a bar must not poison progress for the rest of the run
        let mut guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut guard);
    }
}

impl cautraj_pipeline::Observer for Bars {
    fn start(&self, stage: &str, total: Option<u64>) {
        let pb = progress(total.unwrap_or(0), stage, self.quiet);
        self.with(|b| {
            if let Some(old) = b.replace(pb) {
                old.finish_and_clear();
            }
        });
    }
    fn advance(&self, n: u64) {
        self.with(|b| {
            if let Some(pb) = b {
                pb.inc(n);
            }
        });
    }
    fn finish(&self) {
        self.with(|b| {
            if let Some(pb) = b.take() {
                pb.finish_and_clear();
            }
        });
    }
}

/// Reads and extracts every recording of a highD folder (in parallel, with a progress bar).
pub fn extract_highd(src: &HighdSource, cfg: &ExtractConfig, quiet: bool) -> Result<Extraction> {
    let files = src.files()?;
    let pb = progress(files.len() as u64, "recordings", quiet);
    let parts: Vec<Extraction> = files
        .par_iter()
        .map(|f| {
            let rec = read_recording(f)?;
            let ex = extract_recording(&rec, cfg);
            pb.inc(1);
            Ok::<_, cautraj_ingest::IngestError>(ex)
        })
        .collect::<std::result::Result<_, _>>()?;
    pb.finish_and_clear();
    let mut all = Extraction::default();
    for p in parts {
        all.merge(p);
    }
    Ok(all)
}

/// Reads and extracts every recording of several datasets, pooled, with a progress bar
/// ([`cautraj_pipeline::extract_sources`]).
pub fn extract_datasets(
    datasets: &[Dataset],
    recordings: Option<&[u32]>,
    cfg: &ExtractConfig,
    quiet: bool,
) -> Result<Extraction> {
    let sources: Vec<&dyn cautraj_core::TrajectorySource> = datasets
        .iter()
        .map(|d| d as &dyn cautraj_core::TrajectorySource)
        .collect();
    let mut all = cautraj_pipeline::extract_sources(
        &sources,
        recordings,
        std::slice::from_ref(cfg),
        &Bars::new(quiet),
    )?;
    Ok(all.remove(0))
}

/// The datasets named on the command line, highD first, then CitySim, NGSIM, exiD.
pub fn datasets_of(a: &ExtractArgs) -> Result<Vec<Dataset>> {
    let mut ds = Vec::new();
    for p in &a.highd {
        if !p.is_dir() {
            bail!("{}: not a folder", p.display());
        }
        ds.push(Dataset::Highd(p.clone()));
    }
    for p in &a.citysim {
        if !p.is_dir() {
            bail!("{}: not a folder", p.display());
        }
        ds.push(Dataset::Citysim(p.clone()));
    }
    for p in &a.ngsim {
        if !p.exists() {
            bail!("{}: no such file or folder", p.display());
        }
        ds.push(Dataset::Ngsim(p.clone(), a.location.clone()));
    }
    if !a.location.is_empty() && a.ngsim.is_empty() {
        bail!("--location selects NGSIM locations: give the combined CSV with --ngsim FILE");
    }
    for p in &a.exid {
        if !p.is_dir() {
            bail!("{}: not a folder", p.display());
        }
        ds.push(Dataset::Exid(p.clone()));
    }
    if ds.is_empty() {
        bail!(
            "no input: give at least one of --highd DIR, --citysim DIR, --ngsim FILE, --exid DIR"
        );
    }
    Ok(ds)
}

pub fn print_summary(ex: &Extraction) {
    let mut per: std::collections::BTreeMap<&str, usize> = Default::default();
    for lc in &ex.lane_changes {
        *per.entry(lc.id.source.as_str()).or_default() += 1;
    }
    println!("recordings  {:>8}", ex.recordings);
    println!("vehicles    {:>8}", ex.vehicles);
    println!("rows        {:>8}", ex.rows);
    println!("candidates  {:>8}", ex.candidates);
    println!("valid       {:>8}", ex.lane_changes.len());
    if per.len() > 1 {
        for (source, n) in &per {
            println!("  {source:<24}{n:>8}");
        }
    }
    println!("rejected by reason:");
    for (reason, n) in ex.rejection_counts() {
        if n > 0 {
            println!("  {reason:<24}{n:>8}");
        }
    }
}

/// The interaction-strength model: the named field, with the lateral margin from the mean
/// width of the target lanes of the cases (the default 3.75 m when there are none).
pub fn build_risk(
    field: &str,
    config: Option<&PathBuf>,
    cases: &[cautraj_core::LaneChange],
) -> Result<InteractionStrength<AnyField>> {
    let rc: RiskConfig = crate::load_json(config.map(PathBuf::as_path), "risk config")?;
    let kind: FieldKind = field.parse()?;
    Ok(cautraj_pipeline::risk_for_cases(kind, &rc, cases)?)
}

/// Prints min, quartiles, max and the share of zeros of a column.
pub fn print_distribution(name: &str, v: &[f64]) {
    if v.is_empty() {
        return;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
    let zeros = s.iter().filter(|x| **x == 0.0).count() as f64 / s.len() as f64;
    println!(
        "{name}: min {:.4}  q1 {:.4}  median {:.4}  q3 {:.4}  max {:.4}  zeros {:.1} %",
        s[0],
        q(0.25),
        q(0.5),
        q(0.75),
        s[s.len() - 1],
        100.0 * zeros
    );
}

pub fn run(a: &ExtractArgs) -> Result<()> {
    let datasets = datasets_of(a)?;
    let cfg = load_config(a.config.as_ref())?;
    let ex = if let [Dataset::Highd(dir)] = datasets.as_slice() {
        // the highD-only path, reading recording by recording as before
        let src = HighdSource {
            dir: dir.clone(),
            recordings: a.recordings.clone(),
        };
        extract_highd(&src, &cfg, a.quiet)?
    } else {
        extract_datasets(&datasets, a.recordings.as_deref(), &cfg, a.quiet)?
    };
    let risk = build_risk(&a.field, a.risk_config.as_ref(), &ex.lane_changes)?;
    let table = cautraj_ingest::feature_table(&ex.lane_changes, cfg.aggregate, Some(&risk));
    let paths = cautraj_ingest::write_outputs(&a.out, &ex, &table, Some(&risk))?;
    print_summary(&ex);
    if let Ok(y) = table.column(cautraj_core::table::OUTCOME) {
        print_distribution("y", y);
    }
    println!("wrote {}", paths.lane_changes_parquet.display());
    Ok(())
}
