//! `probecal completions SHELL`: the shell completion script for probecal's
//! commands and flags (`clap_complete`), on standard output. For bash:
//! `probecal completions bash > ~/.local/share/bash-completion/completions/probecal`.

use super::{Cli, Exit};
use clap::CommandFactory as _;
use std::io::Write as _;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The shell to complete for.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut Cli::command(), "probecal", &mut script);
    std::io::stdout().lock().write_all(&script)?;
    Ok(Exit::Success)
}
