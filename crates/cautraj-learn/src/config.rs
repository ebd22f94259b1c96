//! Model choice as data: a serde configuration for the three regressors and the
//! [`fit_predict`] entry point of the `cautraj fit` command.

use std::fmt;
use std::str::FromStr;

use cautraj_core::{FitError, MatRef, Predict, Regressor};
use serde::{Deserialize, Serialize};

use crate::gbm::{GbmModel, GbmParams, GradientBoosting};
use crate::rf::{RandomForest, RfModel, RfParams};
use crate::svr::{Svr, SvrModel, SvrParams};

/// Which regressor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    Gbm,
    Rf,
    Svr,
}

impl FromStr for ModelKind {
    type Err = FitError;
    fn from_str(s: &str) -> Result<Self, FitError> {
        match s.to_ascii_lowercase().as_str() {
            "gbm" | "gradient-boosting" | "boosting" => Ok(Self::Gbm),
            "rf" | "random-forest" | "forest" => Ok(Self::Rf),
            "svr" | "svm" => Ok(Self::Svr),
            other => Err(FitError::Config(format!(
                "unknown model {other:?} (expected gbm, rf or svr)"
            ))),
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Gbm => "gbm",
            Self::Rf => "rf",
            Self::Svr => "svr",
        })
    }
}

/// A regressor with its settings. JSON form: `{"model": "gbm", "n_trees": 300, ...}`;
/// omitted settings take their documented defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase")]
pub enum ModelConfig {
    Gbm(GbmParams),
    Rf(RfParams),
    Svr(SvrParams),
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self::Gbm(GbmParams::default())
    }
}

impl ModelConfig {
    /// The defaults of a model kind.
    pub fn default_for(kind: ModelKind) -> Self {
        match kind {
            ModelKind::Gbm => Self::Gbm(GbmParams::default()),
            ModelKind::Rf => Self::Rf(RfParams::default()),
            ModelKind::Svr => Self::Svr(SvrParams::default()),
        }
    }
    /// Settings for `kind` from a JSON object (e.g. the `--config FILE` of `cautraj fit`).
    /// The `"model"` tag may be omitted; if present it must agree with `kind`. Omitted
    /// settings take their defaults; unknown JSON is a `FitError::Config`.
    pub fn from_json(kind: ModelKind, json: &str) -> Result<Self, FitError> {
        let bad = |e: serde_json::Error| FitError::Config(format!("model config: {e}"));
        let mut v: serde_json::Value = serde_json::from_str(json).map_err(bad)?;
        let obj = v
            .as_object_mut()
            .ok_or_else(|| FitError::Config("model config must be a JSON object".into()))?;
        match obj.get("model").and_then(|m| m.as_str()) {
            None => {
                obj.insert("model".into(), serde_json::Value::String(kind.to_string()));
            }
            Some(m) if m.parse::<ModelKind>()? == kind => {
                obj.insert("model".into(), serde_json::Value::String(kind.to_string()));
            }
            Some(m) => {
                return Err(FitError::Config(format!(
                    "config is for model {m:?} but {kind} was requested"
                )));
            }
        }
        serde_json::from_value(v).map_err(bad)
    }

    pub fn kind(&self) -> ModelKind {
        match self {
            Self::Gbm(_) => ModelKind::Gbm,
            Self::Rf(_) => ModelKind::Rf,
            Self::Svr(_) => ModelKind::Svr,
        }
    }
    /// Sets the seed of the tree models (SVR is deterministic).
    pub fn with_seed(mut self, seed: u64) -> Self {
        match &mut self {
            Self::Gbm(p) => p.seed = seed,
            Self::Rf(p) => p.seed = seed,
            Self::Svr(_) => {}
        }
        self
    }
}

/// A fitted model of any kind (serialisable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase")]
pub enum AnyModel {
    Gbm(GbmModel),
    Rf(RfModel),
    Svr(SvrModel),
}

impl AnyModel {
    /// Checked prediction (width and finiteness).
    pub fn try_predict(&self, x: MatRef<'_>) -> Result<Vec<f64>, FitError> {
        match self {
            Self::Gbm(m) => m.try_predict(x),
            Self::Rf(m) => m.try_predict(x),
            Self::Svr(m) => m.try_predict(x),
        }
    }
}

impl Predict for AnyModel {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        match self {
            Self::Gbm(m) => m.predict(x),
            Self::Rf(m) => m.predict(x),
            Self::Svr(m) => m.predict(x),
        }
    }
}

impl Regressor for ModelConfig {
    type Model = AnyModel;
    fn name(&self) -> String {
        self.kind().to_string()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<AnyModel, FitError> {
        fit_model(self, x, y)
    }
    fn fit_weighted(&self, x: MatRef<'_>, y: &[f64], w: &[f64]) -> Result<AnyModel, FitError> {
        Ok(match self {
            Self::Gbm(p) => AnyModel::Gbm(GradientBoosting::new(p.clone()).fit_weighted(x, y, w)?),
            Self::Rf(p) => AnyModel::Rf(RandomForest::new(p.clone()).fit_weighted(x, y, w)?),
            Self::Svr(p) => AnyModel::Svr(Svr::new(p.clone()).fit_weighted(x, y, w)?),
        })
    }
}

/// Fits the configured model.
pub fn fit_model(cfg: &ModelConfig, x: MatRef<'_>, y: &[f64]) -> Result<AnyModel, FitError> {
    Ok(match cfg {
        ModelConfig::Gbm(p) => AnyModel::Gbm(GradientBoosting::new(p.clone()).fit(x, y)?),
        ModelConfig::Rf(p) => AnyModel::Rf(RandomForest::new(p.clone()).fit(x, y)?),
        ModelConfig::Svr(p) => AnyModel::Svr(Svr::new(p.clone()).fit(x, y)?),
    })
}

/// Fits the configured model on `(train, y)` and predicts the rows of `predict` (same
/// columns). Typed errors for empty input, length or width mismatches and non-finite values
/// (`NonFinite { what: "prediction features", row }` for the prediction matrix).
pub fn fit_predict(
    cfg: &ModelConfig,
    train: MatRef<'_>,
    y: &[f64],
    predict: MatRef<'_>,
) -> Result<Vec<f64>, FitError> {
    crate::check_training(train, y, None)?;
    crate::check_predict(predict, train.ncols())?;
    fit_model(cfg, train, y)?.try_predict(predict)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_round_trips_with_defaults() {
        let c: ModelConfig = serde_json::from_str(r#"{"model":"gbm","n_trees":7}"#).unwrap();
        match &c {
            ModelConfig::Gbm(p) => {
                assert_eq!(p.n_trees, 7);
                assert_eq!(p.max_depth, GbmParams::default().max_depth);
            }
            _ => panic!("wrong kind"),
        }
        let s = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<ModelConfig>(&s).unwrap(), c);
        let r: ModelConfig = serde_json::from_str(r#"{"model":"svr"}"#).unwrap();
        assert_eq!(r, ModelConfig::default_for(ModelKind::Svr));
        assert_eq!("RF".parse::<ModelKind>().unwrap(), ModelKind::Rf);
        assert!("xgb".parse::<ModelKind>().is_err());
        let c = ModelConfig::from_json(ModelKind::Rf, r#"{"n_trees": 10}"#).unwrap();
        assert_eq!(
            c,
            ModelConfig::Rf(RfParams {
                n_trees: 10,
                ..RfParams::default()
            })
        );
        assert!(ModelConfig::from_json(ModelKind::Rf, r#"{"model": "svr"}"#).is_err());
        assert!(ModelConfig::from_json(ModelKind::Gbm, "[1]").is_err());
        // a typo is an error, not a silently ignored setting
        assert!(ModelConfig::from_json(ModelKind::Gbm, r#"{"n_tress": 10}"#).is_err());
        let es = ModelConfig::from_json(ModelKind::Gbm, r#"{"early_stopping": {"patience": 5}}"#)
            .unwrap();
        match es {
            ModelConfig::Gbm(p) => assert_eq!(p.early_stopping.unwrap().patience, 5),
            _ => panic!("wrong kind"),
        }
    }
}
