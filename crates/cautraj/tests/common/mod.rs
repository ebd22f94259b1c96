//! Shared helpers of the binary's integration tests.
#![allow(dead_code)] // each test file uses a subset

use std::path::PathBuf;
use std::process::{Command, Output};

/// The `cautraj` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cautraj"))
}

/// The workspace's `fixtures/` folder.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

/// Asserts that the run succeeded (showing its stderr if not) and returns its stdout.
pub fn succeeded(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Asserts that the run failed and returns its stderr.
pub fn failed(o: &Output) -> String {
    assert!(
        !o.status.success(),
        "expected a failure; stdout:\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}
