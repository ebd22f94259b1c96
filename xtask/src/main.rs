//! `cargo xtask reproduce [--release] [ARGS]`: builds the `cautraj` binary and runs
//! `cautraj reproduce ARGS` (see `cautraj reproduce --help`). The xtask holds no pipeline
//! logic of its own; it only saves the user from remembering the build.
//!
//! The binary is the dev profile's by default: the workspace builds its own crates at
//! opt-level 2 there, so the reproduction runs as fast as in release (and writes the same
//! `summary.json`), while the first build from a fresh target folder skips optimising
//! polars, by far the longest part of a release build; it also shares its artifacts with
//! `cargo test`. `--release` builds and runs the release binary instead.

use std::path::PathBuf;
use std::process::{Command, ExitCode};

use anyhow::{Context, Result, bail};

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace root")
        .to_path_buf()
}

fn run() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let task = args.next().unwrap_or_default();
    let mut rest: Vec<String> = args.collect();
    match task.as_str() {
        "reproduce" => {
            let release = rest.iter().any(|a| a == "--release");
            rest.retain(|a| a != "--release");
            let root = workspace_root();
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let t0 = std::time::Instant::now();
            let mut build = Command::new(&cargo);
            build
                .current_dir(&root)
                .args(["build", "--package", "cautraj"]);
            if release {
                build.arg("--release");
            }
            // `cargo run` gave this process the xtask package's CARGO_PKG_* and manifest
            // variables; some build scripts (ring's) rerun when those differ, which would
            // rebuild half of the release tree whenever `cargo build --release` from a shell
            // and `cargo xtask` alternate
            for (key, _) in std::env::vars_os() {
                if is_cargo_run_variable(&key.to_string_lossy()) {
                    build.env_remove(&key);
                }
            }
            let status = build.status().context("cannot run cargo")?;
            if !status.success() {
                bail!("build of cautraj failed");
            }
            let profile = if release { "release" } else { "debug" };
            eprintln!(
                "xtask: {} build ready in {:.1} s",
                if release { "release" } else { "dev-profile" },
                t0.elapsed().as_secs_f64()
            );
            let target = std::env::var_os("CARGO_TARGET_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| root.join("target"));
            let bin = target.join(profile).join("cautraj");
            let status = Command::new(&bin)
                .current_dir(&root)
                .arg("reproduce")
                .args(&rest)
                .status()
                .with_context(|| format!("cannot run {}", bin.display()))?;
            if !status.success() {
                bail!("cautraj reproduce failed");
            }
            Ok(())
        }
        "" | "help" | "--help" | "-h" => {
            println!(
                "usage: cargo xtask reproduce [--release] [--data sim|highd:DIR|citysim:DIR|ngsim:FILE|exid:DIR] [--out DIR] [--quick] [--seed S] (see `cautraj reproduce --help`)"
            );
            Ok(())
        }
        other => bail!("unknown task `{other}` (try `cargo xtask help`)"),
    }
}

/// Variables that `cargo run` sets for the binary it runs (not for a shell).
fn is_cargo_run_variable(key: &str) -> bool {
    key.starts_with("CARGO_PKG_")
        || matches!(
            key,
            "CARGO_MANIFEST_DIR"
                | "CARGO_MANIFEST_PATH"
                | "CARGO_MANIFEST_LINKS"
                | "CARGO_CRATE_NAME"
                | "CARGO_BIN_NAME"
                | "CARGO_PRIMARY_PACKAGE"
                | "OUT_DIR"
        )
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::is_cargo_run_variable;

    #[test]
    fn only_the_variables_of_cargo_run_are_dropped() {
        for k in [
            "CARGO_PKG_NAME",
            "CARGO_PKG_VERSION_MAJOR",
            "CARGO_MANIFEST_DIR",
            "OUT_DIR",
        ] {
            assert!(is_cargo_run_variable(k), "{k}");
        }
        for k in [
            "CARGO_HOME",
            "CARGO_TARGET_DIR",
            "CARGO",
            "PATH",
            "RUSTFLAGS",
        ] {
            assert!(!is_cargo_run_variable(k), "{k}");
        }
    }
}
