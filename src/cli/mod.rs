//! The `probecal` command line: one file per subcommand, each with its arguments
//! and its `run`. Errors are printed with their cause chain and exit with a
//! documented code:
//!
//! | code | meaning |
//! |------|---------|
//! | 0 | success |
//! | 1 | the job failed (an error not covered below) |
//! | 2 | bad usage or bad input (a file, a field, a value) |
//! | 3 | the controller or the serial line failed |
//! | 4 | the job ran, but the result did not pass the user's threshold |
//! | 130 | stopped at the user's request (Ctrl-C), after the current retract; the log holds every touch so far |
//!
//! Colour (the log lines and `error:`) goes to a terminal only, never to a file
//! or a pipe, and never when `NO_COLOR` is set: the choice clap makes for its
//! own messages (`anstream`).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// A line for the person watching, on standard error, as `eprintln!` prints
/// it, except that a standard error nobody reads any more (the terminal of an
/// unattended collection closed, `2>&1 | head`) loses the message and not the
/// command: `eprintln!` panics there, which in `collect` or `run` would end a
/// collection between touches for want of a reader.
macro_rules! note {
    () => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr());
    }};
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod check_listing;
pub mod collect;
pub mod compensate;
pub mod completions;
pub mod export;
pub mod fk;
pub mod design;
pub mod identify;
pub mod ik;
pub mod model;
pub mod ports;
pub mod replay;
pub mod run;
pub mod simulate;
pub mod simulate_cmm;
pub mod simulate_accuracy;
pub mod simulate_inverse;

/// The version of the JSON documents `--json` prints (`protocols/outputs.md`
/// says what each holds and in which units). It changes when a field is
/// renamed, removed or changes its meaning or unit; added fields keep it.
pub const JSON_SCHEMA_VERSION: u32 = 1;

/// Standard output for a command's results. A reader that closes early
/// (`probecal identify LOG | head`) ends the printing, not the command: what
/// the command writes to disk after printing (a report, a model) is still
/// written, nothing panics, and the exit code is the command's own.
pub(crate) struct Results {
    out: std::io::StdoutLock<'static>,
    closed: bool,
}

/// The command's [`Results`] writer.
pub(crate) fn results() -> Results {
    Results { out: std::io::stdout().lock(), closed: false }
}

impl std::io::Write for Results {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        if self.closed {
            return Ok(bytes.len());
        }
        match self.out.write(bytes) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.closed = true;
                Ok(bytes.len())
            }
            other => other,
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self.out.flush() {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.closed = true;
                Ok(())
            }
            other => other,
        }
    }
}

/// A `--json` document: `{"schema_version": …, "document": KIND, …body}`, the
/// body's fields at the top level beside the two (so `jq .errors` reads an
/// identification as before).
pub fn json_document<T: serde::Serialize>(document: &str, body: &T) -> serde_json::Result<String> {
    #[derive(serde::Serialize)]
    struct Document<'a, T> {
        schema_version: u32,
        document: &'a str,
        #[serde(flatten)]
        body: &'a T,
    }
    serde_json::to_string_pretty(&Document { schema_version: JSON_SCHEMA_VERSION, document, body })
}

/// Exit codes, as documented above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Success = 0,
    Failure = 1,
    BadInput = 2,
    Controller = 3,
    NotPassed = 4,
    /// 128 + SIGINT, as a shell reports a process Ctrl-C ended.
    Interrupted = 130,
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(e as u8)
    }
}

/// An error that knows which exit code it deserves, and optionally a hint saying
/// what to do next.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct CliError {
    pub exit: Exit,
    pub hint: Option<String>,
    #[source]
    pub error: anyhow::Error,
}

impl CliError {
    pub fn bad_input(error: impl Into<anyhow::Error>) -> Self {
        CliError { exit: Exit::BadInput, hint: None, error: error.into() }
    }

    pub fn controller(error: impl Into<anyhow::Error>) -> Self {
        CliError { exit: Exit::Controller, hint: None, error: error.into() }
    }

    pub fn with_hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
}

#[derive(Debug, Parser)]
#[command(name = "probecal", version, about = "Unattended robot recalibration with a trigger probe and a flat plate")]
pub struct Cli {
    /// More log output (repeat for more); logs go to standard error.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The whole job: collect touches, identify, verify, report (`--sim`: against the simulated PUMA).
    Run(run::RunArgs),
    /// Collect a plan's touches from a controller into a touch log.
    Collect(collect::CollectArgs),
    /// Re-run a captured session and check it reproduces its touches and parameters.
    Replay(replay::ReplayArgs),
    /// Compare a VAL II location listing (name / #name pairs) with the probe model.
    CheckListing(check_listing::Args),
    /// The TOOL location (X Y Z O A T) for joint readings J1 … J6 (degrees).
    Fk(fk::Args),
    /// The joint readings for a location X Y Z O A T (closed-form PUMA inverse).
    Ik(ik::Args),
    /// Compensate a listing's targets with identified errors (thesis §7.3).
    Compensate(compensate::Args),
    /// Write the calibrated model as a URDF (for ROS) and its parameters as YAML.
    Export(export::Args),
    /// List the serial ports of this machine.
    Ports(ports::Args),
    /// Print the shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(completions::Args),
    /// Choose a plan's touch locations before the arm moves, with the 3-D accuracy they predict.
    Design(design::DesignArgs),
    /// Identify the kinematic errors from a touch log (thesis §5.2–5.3).
    Identify(identify::IdentifyArgs),
    /// Run one of the thesis's simulation studies: planes (§5.5.1, Tables 5.2–5.5), CMM (Chapter 4), accuracy model (Chapter 6), inverse compensation (§7.2.2).
    Simulate(simulate::SimulateArgs),
}

/// Runs the command line and returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    match run(cli) {
        Ok(code) => code.into(),
        Err(err) => report(&err),
    }
}

fn run(cli: Cli) -> anyhow::Result<Exit> {
    match cli.command {
        Command::Run(args) => run::run(args),
        Command::Collect(args) => collect::run(args),
        Command::Replay(args) => replay::run(args),
        Command::CheckListing(args) => check_listing::run(args),
        Command::Fk(args) => fk::run(args),
        Command::Ik(args) => ik::run(args),
        Command::Compensate(args) => compensate::run(args),
        Command::Export(args) => export::run(args),
        Command::Ports(args) => ports::run(args),
        Command::Completions(args) => completions::run(args),
        Command::Design(args) => design::run(args),
        Command::Identify(args) => identify::run(args),
        Command::Simulate(args) => match args.protocol {
            simulate::Protocol::Cmm => simulate_cmm::run(&args),
            simulate::Protocol::AccuracyModel => simulate_accuracy::run(&args),
            simulate::Protocol::InverseCompensation => simulate_inverse::run(&args),
            simulate::Protocol::Table52 | simulate::Protocol::Table54 => simulate::run(args),
        },
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("PROBECAL_LOG").unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    // A log line nobody can read any more is dropped: by default the
    // subscriber reports a failed write with `eprintln!`, which panics on
    // the same closed standard error (see `note!`).
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(colour_on_stderr()).log_internal_errors(false).try_init();
}

/// Whether standard error takes colour: a terminal, and no `NO_COLOR` (or a
/// `CLICOLOR_FORCE`), as clap decides for its own messages.
fn colour_on_stderr() -> bool {
    anstream::AutoStream::choice(&std::io::stderr()) != anstream::ColorChoice::Never
}

/// Prints an error with its cause chain and hint, and picks the exit code.
fn report(err: &anyhow::Error) -> ExitCode {
    if is_broken_pipe(err) {
        return Exit::Success.into();
    }
    let cli = err.chain().find_map(|e| e.downcast_ref::<CliError>());
    let (exit, hint) = match cli {
        Some(c) => (c.exit, c.hint.as_deref()),
        None => (Exit::Failure, None),
    };
    // `error:` in clap's style for its own errors; anstream drops the style
    // where colour does not belong (see `colour_on_stderr`).
    let style = *clap::builder::styling::Styles::default().get_error();
    {
        use std::io::Write as _;
        let _ = writeln!(anstream::stderr(), "{style}error:{style:#} {err}");
    }
    for text in causes(err) {
        note!("  caused by: {text}");
    }
    if let Some(h) = hint {
        note!("  hint: {h}");
    }
    exit.into()
}

/// The messages of an error's causes worth printing below it. A CliError
/// displays as the error it wraps, which is also its source, and many errors
/// quote their source in their own message (`"{path}: {source}"`): a cause
/// already said by the message above it is left out.
fn causes(err: &anyhow::Error) -> Vec<String> {
    let mut said = vec![err.to_string()];
    for cause in err.chain().skip(1) {
        let text = cause.to_string();
        if !said.iter().any(|s| s.contains(&text)) {
            said.push(text);
        }
    }
    said.split_off(1)
}

fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|e| e.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}
