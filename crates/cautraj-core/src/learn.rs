//! Supervised regressors shared by the causal and prior stages.
//!
//! [`Regressor`] is the typed form (its fitted model is a concrete type that can be saved);
//! [`DynRegressor`] is its object-safe twin for a learner chosen at run time. Every
//! regressor is a `DynRegressor`, and a boxed `DynRegressor` is again a [`Regressor`]
//! (model `Box<dyn Predict>`), so any regressor, the caller's own included, serves
//! wherever the pipeline asks for one: as a DML nuisance or as a prior model.

use std::sync::Arc;

use thiserror::Error;

use crate::matrix::MatRef;

#[derive(Debug, Error, PartialEq)]
pub enum FitError {
    #[error("empty training set")]
    Empty,
    #[error("{rows} feature rows but {targets} targets")]
    Length { rows: usize, targets: usize },
    #[error("non-finite value in {what} at row {row}")]
    NonFinite { what: &'static str, row: usize },
    #[error("invalid setting: {0}")]
    Config(String),
    #[error("{0}")]
    Other(String),
}

/// A fitted model.
pub trait Predict: Send + Sync {
    /// One prediction per row of `x` (row-major, same columns as at fit time).
    fn predict(&self, x: MatRef<'_>) -> Vec<f64>;
}

impl<P: Predict + ?Sized> Predict for Box<P> {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        (**self).predict(x)
    }
}

impl<P: Predict + ?Sized> Predict for Arc<P> {
    fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
        (**self).predict(x)
    }
}

/// A learning algorithm with its settings; `fit` leaves `self` untouched.
pub trait Regressor: Send + Sync {
    type Model: Predict;
    /// A short name for reports (default: the type's name).
    fn name(&self) -> String {
        std::any::type_name::<Self>().to_string()
    }
    fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<Self::Model, FitError>;
    /// Fit with per-row weights; algorithms without weight support return `FitError::Config`.
    fn fit_weighted(
        &self,
        x: MatRef<'_>,
        y: &[f64],
        weights: &[f64],
    ) -> Result<Self::Model, FitError> {
        let _ = (x, y, weights);
        Err(FitError::Config(
            "this regressor does not support sample weights".into(),
        ))
    }
}

/// The object-safe form of [`Regressor`] (see the module documentation): implemented for
/// every regressor whose model is `'static`; `Box<dyn DynRegressor>` and
/// `Arc<dyn DynRegressor>` are regressors again.
pub trait DynRegressor: Send + Sync {
    fn fit_boxed(&self, x: MatRef<'_>, y: &[f64]) -> Result<Box<dyn Predict>, FitError>;
    fn fit_weighted_boxed(
        &self,
        x: MatRef<'_>,
        y: &[f64],
        weights: &[f64],
    ) -> Result<Box<dyn Predict>, FitError>;
    fn regressor_name(&self) -> String;
}

impl<R: Regressor> DynRegressor for R
where
    R::Model: 'static,
{
    fn fit_boxed(&self, x: MatRef<'_>, y: &[f64]) -> Result<Box<dyn Predict>, FitError> {
        Ok(Box::new(self.fit(x, y)?))
    }
    fn fit_weighted_boxed(
        &self,
        x: MatRef<'_>,
        y: &[f64],
        weights: &[f64],
    ) -> Result<Box<dyn Predict>, FitError> {
        Ok(Box::new(self.fit_weighted(x, y, weights)?))
    }
    fn regressor_name(&self) -> String {
        self.name()
    }
}

macro_rules! dyn_regressor {
    ($ptr:ty) => {
        impl Regressor for $ptr {
            type Model = Box<dyn Predict>;
            // through the pointee: the pointer is a `DynRegressor` too (by the blanket
            // impl), and calling its methods would come straight back here
            fn name(&self) -> String {
                (**self).regressor_name()
            }
            fn fit(&self, x: MatRef<'_>, y: &[f64]) -> Result<Box<dyn Predict>, FitError> {
                (**self).fit_boxed(x, y)
            }
            fn fit_weighted(
                &self,
                x: MatRef<'_>,
                y: &[f64],
                weights: &[f64],
            ) -> Result<Box<dyn Predict>, FitError> {
                (**self).fit_weighted_boxed(x, y, weights)
            }
        }
    };
}
dyn_regressor!(Box<dyn DynRegressor>);
dyn_regressor!(Arc<dyn DynRegressor>);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matrix::Mat;

    /// Predicts the training mean.
    struct MeanRegressor;
    struct MeanModel(f64);
    impl Predict for MeanModel {
        fn predict(&self, x: MatRef<'_>) -> Vec<f64> {
            vec![self.0; x.nrows()]
        }
    }
    impl Regressor for MeanRegressor {
        type Model = MeanModel;
        fn name(&self) -> String {
            "mean".into()
        }
        fn fit(&self, _x: MatRef<'_>, y: &[f64]) -> Result<MeanModel, FitError> {
            if y.is_empty() {
                return Err(FitError::Empty);
            }
            Ok(MeanModel(y.iter().sum::<f64>() / y.len() as f64))
        }
    }

    #[test]
    fn a_boxed_regressor_is_a_regressor_with_the_same_fits() {
        let x = Mat::from_columns(&[&[1.0, 2.0, 3.0]]).unwrap();
        let boxed: Box<dyn DynRegressor> = Box::new(MeanRegressor);
        let shared: Arc<dyn DynRegressor> = Arc::new(MeanRegressor);
        fn fit_any<R: Regressor>(r: &R, x: MatRef<'_>) -> (String, Vec<f64>) {
            (r.name(), r.fit(x, &[1.0, 2.0, 6.0]).unwrap().predict(x))
        }
        let want = ("mean".to_string(), vec![3.0; 3]);
        assert_eq!(fit_any(&MeanRegressor, x.as_ref()), want);
        assert_eq!(fit_any(&boxed, x.as_ref()), want);
        assert_eq!(fit_any(&shared, x.as_ref()), want);
        // errors and the unsupported weights pass through unchanged
        assert_eq!(boxed.fit(x.as_ref(), &[]).err(), Some(FitError::Empty));
        assert!(matches!(
            shared.fit_weighted(x.as_ref(), &[1.0; 3], &[1.0; 3]),
            Err(FitError::Config(_))
        ));
    }
}
