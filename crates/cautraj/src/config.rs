//! `cautraj config`: the default settings of a command as JSON, to edit and pass back with
//! that command's `--config` (missing fields take their defaults, so a file may keep only
//! the fields it changes).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

#[derive(Args)]
pub struct ConfigArgs {
    /// Whose settings: the command that reads them with `--config` (`fit-*`: the model of
    /// `cautraj fit --model *`, `gain-grid`: `cautraj weights --grid`).
    pub which: Which,
    /// Write to this file (atomically) instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// `cautraj effects` (cautraj_causal::CausalConfig)
    Effects,
    /// `cautraj extract` (cautraj_ingest::ExtractConfig)
    Extract,
    /// `cautraj risk` and `extract --risk-config` (cautraj_risk::RiskConfig)
    Risk,
    /// `cautraj simulate` (cautraj_sim::SimConfig)
    Simulate,
    /// `cautraj weights` (cautraj_prior::PriorConfig)
    Weights,
    /// `cautraj weights --grid` (cautraj_prior::GainGrid)
    GainGrid,
    /// `cautraj plan` (cautraj_prior::EvalConfig)
    Plan,
    /// `cautraj fit --model gbm`
    FitGbm,
    /// `cautraj fit --model rf`
    FitRf,
    /// `cautraj fit --model svr`
    FitSvr,
}

/// The default settings of `which`, pretty-printed.
pub fn defaults_json(which: Which) -> Result<String> {
    use cautraj_learn::{ModelConfig, ModelKind};
    let json = match which {
        Which::Effects => serde_json::to_string_pretty(&cautraj_causal::CausalConfig::default()),
        Which::Extract => serde_json::to_string_pretty(&cautraj_ingest::ExtractConfig::default()),
        Which::Risk => serde_json::to_string_pretty(&cautraj_risk::RiskConfig::default()),
        Which::Simulate => serde_json::to_string_pretty(&cautraj_sim::SimConfig::default()),
        Which::Weights => serde_json::to_string_pretty(&cautraj_prior::PriorConfig::default()),
        Which::GainGrid => serde_json::to_string_pretty(&cautraj_prior::GainGrid::default()),
        Which::Plan => serde_json::to_string_pretty(&cautraj_prior::EvalConfig::default()),
        Which::FitGbm => serde_json::to_string_pretty(&ModelConfig::default_for(ModelKind::Gbm)),
        Which::FitRf => serde_json::to_string_pretty(&ModelConfig::default_for(ModelKind::Rf)),
        Which::FitSvr => serde_json::to_string_pretty(&ModelConfig::default_for(ModelKind::Svr)),
    };
    Ok(json.context("serialising the default settings")? + "\n")
}

pub fn run(a: &ConfigArgs) -> Result<()> {
    let text = defaults_json(a.which)?;
    match &a.out {
        None => {
            std::io::stdout()
                .write_all(text.as_bytes())
                .context("writing to standard output")?;
        }
        Some(path) => {
            cautraj_ingest::output::write_atomic(path, |f| {
                f.write_all(text.as_bytes()).map_err(|e| e.to_string())
            })?;
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn back<T: serde::de::DeserializeOwned>(w: Which) -> T {
        serde_json::from_str(&defaults_json(w).unwrap()).unwrap()
    }

    /// Every printed default reads back to exactly the default (what `--config` then gets).
    #[test]
    fn printed_defaults_read_back_to_the_defaults() {
        use cautraj_learn::{ModelConfig, ModelKind};
        assert_eq!(
            back::<cautraj_causal::CausalConfig>(Which::Effects),
            cautraj_causal::CausalConfig::default()
        );
        assert_eq!(
            back::<cautraj_ingest::ExtractConfig>(Which::Extract),
            cautraj_ingest::ExtractConfig::default()
        );
        assert_eq!(
            back::<cautraj_risk::RiskConfig>(Which::Risk),
            cautraj_risk::RiskConfig::default()
        );
        assert_eq!(
            back::<cautraj_sim::SimConfig>(Which::Simulate),
            cautraj_sim::SimConfig::default()
        );
        assert_eq!(
            back::<cautraj_prior::PriorConfig>(Which::Weights),
            cautraj_prior::PriorConfig::default()
        );
        assert_eq!(
            back::<cautraj_prior::GainGrid>(Which::GainGrid),
            cautraj_prior::GainGrid::default()
        );
        assert_eq!(
            back::<cautraj_prior::EvalConfig>(Which::Plan),
            cautraj_prior::EvalConfig::default()
        );
        for (w, kind) in [
            (Which::FitGbm, ModelKind::Gbm),
            (Which::FitRf, ModelKind::Rf),
            (Which::FitSvr, ModelKind::Svr),
        ] {
            let text = defaults_json(w).unwrap();
            assert_eq!(
                ModelConfig::from_json(kind, &text).unwrap(),
                ModelConfig::default_for(kind),
                "{w:?}"
            );
        }
    }
}
