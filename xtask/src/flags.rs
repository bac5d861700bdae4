//! xtask's command line, parsed in one place: the task, its arguments, and `--features F`
//! (taken out wherever it stands, for every task).

use anyhow::{Result, bail};

use crate::HELP;

/// A parsed `cargo xtask` command line.
pub struct Flags {
    /// The task (`train`, `bench`, ...).
    pub task: String,
    /// The task's arguments, `--features F` removed.
    pub rest: Vec<String>,
    /// The value of `--features`, if given.
    pub features: Option<String>,
}

impl Flags {
    /// Parse `args` (the command line after `cargo xtask`).
    pub fn parse(mut args: Vec<String>) -> Result<Self> {
        let features = match args.iter().position(|a| a == "--features") {
            Some(i) if i + 1 < args.len() => {
                let f = args.remove(i + 1);
                args.remove(i);
                Some(f)
            }
            Some(_) => bail!("--features needs a value\n{HELP}"),
            None => None,
        };
        if args.is_empty() {
            bail!("no task given\n{HELP}");
        }
        let task = args.remove(0);
        Ok(Self {
            task,
            rest: args,
            features,
        })
    }

    /// The task's arguments as `&str`s.
    pub fn rest(&self) -> Vec<&str> {
        self.rest.iter().map(String::as_str).collect()
    }

    /// `--features F` for cargo, or nothing.
    pub fn feature_args(&self) -> Vec<&str> {
        match &self.features {
            Some(f) => vec!["--features", f.as_str()],
            None => Vec::new(),
        }
    }
}
