//! What the integration tests of the `pano` binary share: running it and reading what it
//! says. (Temporary folders come from `pano-testkit`, like every crate's.)

use std::path::Path;
use std::process::{Command, Output};

/// The `pano` binary under test, as a command to add arguments to: the one Cargo built for
/// these tests, or the one `PANO_BIN` names (the GPU check runs the suite's copy that way).
pub fn pano_command() -> Command {
    Command::new(std::env::var_os("PANO_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_pano").into()))
}

/// Run `pano` with `args` to its end.
pub fn pano(args: &[&str]) -> Output {
    pano_command()
        .args(args)
        .output()
        .expect("the pano binary runs")
}

/// What a run wrote to stderr (pano's messages and errors).
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `p` as an argument (the tests' paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
