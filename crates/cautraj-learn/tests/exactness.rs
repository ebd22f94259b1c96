//! Exactness and determinism tests of the learners (small sizes: they run in debug builds).

use cautraj_learn::binning::BinMapper;
use cautraj_learn::rng::SplitMix64;
use cautraj_learn::synthetic::friedman1;
use cautraj_learn::tree::{GrowOptions, RegressionRule, TreeParams, grow_tree};
use cautraj_learn::{
    Forest, ForestParams, GbmParams, GradientBoosting, Mat, Predict, RandomForest, Regressor,
    RfParams, Sampling,
};

/// Gradient boosting with one tree, learning rate 1 and no regularisation is a single CART
/// regression tree.
#[test]
fn one_tree_gbm_equals_a_regression_tree() {
    let (x, y) = friedman1(400, 1.0, 5);
    let (xt, _) = friedman1(100, 1.0, 6);
    for depth in [1, 3, 5] {
        let gbm = GradientBoosting::new(GbmParams {
            n_trees: 1,
            learning_rate: 1.0,
            lambda: 0.0,
            min_child_weight: 0.0,
            max_depth: depth,
            ..GbmParams::default()
        })
        .fit(x.as_ref(), &y)
        .unwrap();
        let mapper = BinMapper::fit(x.as_ref(), 255).unwrap();
        let data = mapper.transform(x.as_ref()).unwrap();
        let samples: Vec<u32> = (0..400).collect();
        let tree = grow_tree(
            &mapper,
            &data,
            &RegressionRule {
                y: &y,
                weights: None,
            },
            &samples,
            &TreeParams {
                max_depth: depth,
                ..TreeParams::default()
            },
            &GrowOptions::default(),
            &mut SplitMix64::new(0),
        );
        assert_eq!(gbm.trees()[0].n_leaves(), tree.n_leaves());
        for m in [&x, &xt] {
            let a = gbm.predict(m.as_ref());
            for (i, a) in a.iter().enumerate() {
                let b = tree.predict_row(m.row(i));
                assert!((a - b).abs() < 1e-9, "depth {depth} row {i}: {a} vs {b}");
            }
        }
    }
}

/// A row's out-of-bag prediction never uses the row: give one row a huge target and every
/// other row zero; its OOB prediction must be exactly zero while its in-sample one is not.
#[test]
fn rf_oob_predictions_use_only_out_of_bag_samples() {
    let (x, _) = friedman1(60, 0.0, 7);
    for j in [0usize, 17, 59] {
        let mut y = vec![0.0; 60];
        y[j] = 1e6;
        let model = RandomForest::new(RfParams {
            n_trees: 30,
            min_leaf: 8,
            seed: j as u64,
            ..RfParams::default()
        })
        .fit(x.as_ref(), &y)
        .unwrap();
        let oob = model.oob_predictions();
        assert_eq!(oob[j], Some(0.0), "row {j}");
        assert!(model.predict(x.as_ref())[j] > 1e4);
        // leaves hold >= 8 rows, so other rows' OOB predictions do see row j's target
        assert!(oob.iter().filter(|p| p.is_some_and(|v| v > 0.0)).count() > 0);
        // the OOB error is the mean over rows with a prediction
        let (s, c) = oob
            .iter()
            .zip(&y)
            .filter_map(|(p, y)| p.map(|p| (p - y).powi(2)))
            .fold((0.0, 0), |(s, c), e| (s + e, c + 1));
        assert!((model.oob_mse().unwrap() - s / c as f64).abs() < 1e-6);
    }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Same seed, same predictions (bit for bit) with 1 and 2 threads.
#[test]
fn deterministic_for_a_seed_regardless_of_thread_count() {
    // 4000 x 10 so that feature-parallel histogram builds are exercised
    let (x, y) = friedman1(4000, 1.0, 8);
    let (xt, _) = friedman1(200, 1.0, 9);
    let gbm = GradientBoosting::new(GbmParams {
        n_trees: 15,
        subsample: 0.7,
        colsample: 0.8,
        seed: 3,
        ..GbmParams::default()
    });
    let run_gbm = || gbm.fit(x.as_ref(), &y).unwrap().predict(xt.as_ref());
    let a1 = in_pool(1, run_gbm);
    let a2 = in_pool(2, run_gbm);
    assert_eq!(a1, a2);

    let (xs, ys) = friedman1(600, 1.0, 10);
    let rf = RandomForest::new(RfParams {
        n_trees: 12,
        mtry: Some(4),
        seed: 4,
        ..RfParams::default()
    });
    let run_rf = || {
        let m = rf.fit(xs.as_ref(), &ys).unwrap();
        (m.predict(xt.as_ref()), m.oob_predictions().to_vec())
    };
    assert_eq!(in_pool(1, run_rf), in_pool(2, run_rf));

    let rule = RegressionRule {
        y: &ys,
        weights: None,
    };
    let fp = ForestParams {
        n_trees: 10,
        sampling: Sampling::Subsample { fraction: 0.4 },
        honesty: Some(0.5),
        ci_group_size: 2,
        keep_leaf_samples: true,
        seed: 5,
        tree: TreeParams {
            min_leaf: 5,
            mtry: Some(5),
            ..TreeParams::default()
        },
        ..ForestParams::default()
    };
    let run_forest = || {
        let f = Forest::fit(xs.as_ref(), &rule, &fp).unwrap();
        (f.predict(xt.as_ref()), f.weights(xt.row(0)))
    };
    assert_eq!(in_pool(1, run_forest), in_pool(2, run_forest));

    // and a different seed gives a different model
    let other = GradientBoosting::new(GbmParams {
        seed: 99,
        ..gbm.params.clone()
    })
    .fit(x.as_ref(), &y)
    .unwrap()
    .predict(xt.as_ref());
    assert_ne!(a1, other);
}

/// Early stopping keeps the best validation round and never more trees than allowed.
#[test]
fn early_stopping_truncates_at_the_best_round() {
    let (x, y) = friedman1(800, 1.0, 11);
    let m = GradientBoosting::new(GbmParams {
        n_trees: 400,
        learning_rate: 0.3,
        early_stopping: Some(cautraj_learn::EarlyStopping {
            validation_fraction: 0.2,
            patience: 10,
        }),
        ..GbmParams::default()
    })
    .fit(x.as_ref(), &y)
    .unwrap();
    let losses = m.valid_loss();
    assert!(!losses.is_empty() && losses.len() < 400, "{}", losses.len());
    let best = losses
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    assert_eq!(m.trees().len(), best + 1);
}

/// Boosting fits Friedman #1 far better than the mean and weights act like repetition.
#[test]
fn gbm_learns_and_weights_equal_duplication() {
    let (x, y) = friedman1(500, 0.5, 12);
    let (xt, yt) = friedman1(300, 0.0, 13);
    let p = GbmParams {
        n_trees: 100,
        learning_rate: 0.1,
        min_child_weight: 0.0,
        ..GbmParams::default()
    };
    let m = GradientBoosting::new(p.clone())
        .fit(x.as_ref(), &y)
        .unwrap();
    let pred = m.predict(xt.as_ref());
    let mean = yt.iter().sum::<f64>() / yt.len() as f64;
    let r = cautraj_learn::synthetic::rmse(&pred, &yt);
    let r0 = cautraj_learn::synthetic::rmse(&vec![mean; yt.len()], &yt);
    assert!(r < 0.5 * r0, "{r} vs {r0}");

    // weight 2 on the first 50 rows == those rows duplicated (on a 40-level grid, so that
    // both fits bin identically)
    let xg: Vec<f64> = x.as_slice().iter().map(|v| (v * 40.0).floor()).collect();
    let x = Mat::from_row_major(500, 10, xg).unwrap();
    let mut w = vec![1.0; 500];
    w[..50].iter_mut().for_each(|v| *v = 2.0);
    let mw = GradientBoosting::new(p.clone())
        .fit_weighted(x.as_ref(), &y, &w)
        .unwrap();
    let mut rows: Vec<usize> = (0..500).collect();
    rows.extend(0..50);
    let xd: Mat = x.as_ref().select_rows(&rows);
    let yd: Vec<f64> = rows.iter().map(|&i| y[i]).collect();
    let md = GradientBoosting::new(p).fit(xd.as_ref(), &yd).unwrap();
    let a = mw.predict(x.as_ref());
    let b = md.predict(x.as_ref());
    let diff = cautraj_learn::synthetic::rmse(&a, &b);
    assert!(diff < 1e-6, "{diff}");
}

/// Fitted models survive a serde round trip (JSON) with the same predictions.
#[test]
fn models_round_trip_through_serde() {
    use cautraj_learn::{AnyModel, ModelConfig, ModelKind, fit_model};
    let (x, y) = friedman1(300, 1.0, 14);
    let (xt, _) = friedman1(50, 1.0, 15);
    for kind in [ModelKind::Gbm, ModelKind::Rf, ModelKind::Svr] {
        let cfg = match ModelConfig::default_for(kind) {
            ModelConfig::Gbm(p) => ModelConfig::Gbm(GbmParams { n_trees: 30, ..p }),
            ModelConfig::Rf(p) => ModelConfig::Rf(RfParams { n_trees: 10, ..p }),
            other => other,
        };
        let m = fit_model(&cfg, x.as_ref(), &y).unwrap();
        let json = serde_json::to_string(&m).unwrap();
        let back: AnyModel = serde_json::from_str(&json).unwrap();
        let (a, b) = (m.predict(xt.as_ref()), back.predict(xt.as_ref()));
        for (a, b) in a.iter().zip(&b) {
            assert!((a - b).abs() < 1e-9, "{kind}: {a} vs {b}");
        }
    }
}

/// SVR standardises its inputs: rescaling and shifting a feature leaves predictions unchanged.
#[test]
fn svr_is_invariant_to_feature_scale() {
    let (x, y) = friedman1(200, 0.5, 16);
    let scaled: Vec<f64> = x
        .as_slice()
        .iter()
        .enumerate()
        .map(|(k, v)| if k % 10 == 0 { 1000.0 * v + 7.0 } else { *v })
        .collect();
    let xs = Mat::from_row_major(200, 10, scaled).unwrap();
    let a = cautraj_learn::Svr::default()
        .fit(x.as_ref(), &y)
        .unwrap()
        .predict(x.as_ref());
    let b = cautraj_learn::Svr::default()
        .fit(xs.as_ref(), &y)
        .unwrap()
        .predict(xs.as_ref());
    let d = cautraj_learn::synthetic::rmse(&a, &b);
    assert!(d < 1e-6, "{d}");
}

/// Without weights the hessians are exactly 1 and the histograms drop their count channel
/// (the hessian sums are the counts); unit weights keep the channel. Both must grow the
/// same ensemble, bit for bit, including with row subsampling and small nodes.
#[test]
fn unweighted_gbm_equals_unit_weights_bit_for_bit() {
    let (x, y) = friedman1(700, 1.0, 21);
    let p = GbmParams {
        n_trees: 30,
        max_depth: 4,
        min_leaf: 5,
        subsample: 0.8,
        seed: 4,
        ..GbmParams::default()
    };
    let a = GradientBoosting::new(p.clone())
        .fit(x.as_ref(), &y)
        .unwrap();
    let b = GradientBoosting::new(p)
        .fit_weighted(x.as_ref(), &y, &vec![1.0; 700])
        .unwrap();
    assert_eq!(a, b);
}
