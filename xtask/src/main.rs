//! `cargo xtask reproduce [ARGS]`: builds the `cautraj` binary in release mode and runs
//! `cautraj reproduce ARGS` (see `cautraj reproduce --help`). The xtask holds no pipeline
//! logic of its own; it only saves the user from remembering the release build.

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
    let rest: Vec<String> = args.collect();
    match task.as_str() {
        "reproduce" => {
            let root = workspace_root();
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let t0 = std::time::Instant::now();
            let status = Command::new(&cargo)
                .current_dir(&root)
                .args(["build", "--release", "--package", "cautraj"])
                .status()
                .context("cannot run cargo")?;
            if !status.success() {
                bail!("release build of cautraj failed");
            }
            eprintln!(
                "xtask: release build ready in {:.1} s",
                t0.elapsed().as_secs_f64()
            );
            let target = std::env::var_os("CARGO_TARGET_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| root.join("target"));
            let bin = target.join("release").join("cautraj");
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
                "usage: cargo xtask reproduce [--data sim|highd:DIR|citysim:DIR|ngsim:FILE|exid:DIR] [--out DIR] [--quick] [--seed S]"
            );
            Ok(())
        }
        other => bail!("unknown task `{other}` (try `cargo xtask help`)"),
    }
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
