//! `puma-mock`: serves a simulated PUMA 560 and its VAL II-style controller on a
//! pseudo-terminal (the default; the device path is the first line on stdout),
//! on TCP on loopback (the bound address is the first line), or on stdio.
//!
//! ```text
//! puma-mock --scenario mocks/scenarios/thesis-small.toml            # pty
//! puma-mock --scenario … --tcp 127.0.0.1:0 --time-scale 0           # TCP, no waiting
//! puma-mock --scenario … --stdio
//! ```
//!
//! Fault flags add to (and override) the scenario's `[faults]`.
//!
//! A host that starts the mock for itself (`probecal run --sim`) passes
//! `--host-pid` with its own process id: the mock then exits when that process
//! ends, however it ends (SIGKILL included, when the host cannot stop it). The
//! pseudo-terminal cannot tell, since the mock keeps its slave side open so
//! that clients may close and reopen the device.

use clap::{Parser, ValueEnum};
use puma_mock::{Mock, ProbeFault, Scenario, ServeOptions, scenario::InjectedError};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ProbeFlag {
    Ok,
    NeverTriggers,
    StuckOn,
}

#[derive(Debug, Parser)]
#[command(name = "puma-mock", version, about = "A simulated PUMA 560 behind a VAL II-style controller")]
struct Args {
    /// The scenario file (TOML, see mocks/scenarios/).
    #[arg(long)]
    scenario: PathBuf,
    /// Seed of the world and the faults (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Serve on TCP at this address (e.g. 127.0.0.1:0) instead of a pty.
    #[arg(long, conflicts_with = "stdio")]
    tcp: Option<String>,
    /// Serve on stdin/stdout instead of a pty.
    #[arg(long)]
    stdio: bool,
    /// Real seconds per simulated second: 1 is real time, 0 waits for nothing.
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Probability that a byte to the host is lost.
    #[arg(long)]
    drop_rate: Option<f64>,
    /// Probability that a byte to the host is garbled.
    #[arg(long)]
    garble_rate: Option<f64>,
    /// Probability that a byte to the host is held back by --delay-ms.
    #[arg(long)]
    delay_rate: Option<f64>,
    #[arg(long)]
    delay_ms: Option<f64>,
    /// A probe fault.
    #[arg(long, value_enum)]
    probe: Option<ProbeFlag>,
    /// A face that is not there (repeatable).
    #[arg(long)]
    no_plate: Vec<String>,
    /// Arm power is lost during this motion (from 1).
    #[arg(long)]
    power_loss_at: Option<u64>,
    /// The line goes dead after this many bytes from the host.
    #[arg(long)]
    dead_after: Option<u64>,
    /// An error reply instead of command N: `N:Text` (repeatable).
    #[arg(long)]
    error_reply: Vec<String>,
    /// Exit when this process (the mock's parent, the host that started it) ends.
    #[arg(long, value_name = "PID")]
    host_pid: Option<u32>,
}

/// How often the parent is looked at where no parent-death signal exists.
const PARENT_POLL: std::time::Duration = std::time::Duration::from_millis(100);

/// Arranges for the mock to end with its host, process `host`, which must be
/// its parent. On Linux the kernel sends SIGTERM when the parent goes (the
/// parent-death signal; strictly, when the parent's thread that started the
/// mock ends, which for `probecal run` is its main thread). Elsewhere, and as a
/// second guard, a task watches the parent process id, which changes when the
/// mock is adopted. A host already gone before this runs is seen the same way.
fn end_with_host(host: u32) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM).map_err(|e| format!("--host-pid: prctl(PR_SET_PDEATHSIG): {e}"))?;
    let parent = || nix::unistd::getppid().as_raw() as u32;
    if parent() != host {
        return Err(format!("--host-pid {host}: the parent is process {}, so the host has gone (or is not the parent)", parent()));
    }
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(PARENT_POLL);
        loop {
            tick.tick().await;
            if parent() != host {
                tracing::info!(host, "the host has gone: exiting");
                std::process::exit(0);
            }
        }
    });
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_env_filter(tracing_subscriber::EnvFilter::from_default_env()).init();
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("puma-mock: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let mut scenario = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    let f = &mut scenario.faults;
    if let Some(v) = args.drop_rate { f.drop_rate = v }
    if let Some(v) = args.garble_rate { f.garble_rate = v }
    if let Some(v) = args.delay_rate { f.delay_rate = v }
    if let Some(v) = args.delay_ms { f.delay_ms = v }
    if let Some(p) = args.probe {
        f.probe = match p {
            ProbeFlag::Ok => ProbeFault::None,
            ProbeFlag::NeverTriggers => ProbeFault::NeverTriggers,
            ProbeFlag::StuckOn => ProbeFault::StuckOn,
        };
    }
    f.no_plate.extend(args.no_plate.iter().cloned());
    if args.power_loss_at.is_some() { f.power_loss_at_motion = args.power_loss_at }
    if args.dead_after.is_some() { f.dead_after_bytes = args.dead_after }
    for e in &args.error_reply {
        let (n, text) = e.split_once(':').ok_or_else(|| format!("--error-reply {e:?}: expected N:Text"))?;
        let command = n.trim().parse().map_err(|_| format!("--error-reply {e:?}: {n:?} is not a command number"))?;
        f.error_replies.push(InjectedError { command, text: text.trim().to_string() });
    }
    if !(args.time_scale.is_finite() && args.time_scale >= 0.0) {
        return Err(format!("--time-scale {}: must be finite and non-negative", args.time_scale));
    }
    scenario.check().map_err(|(field, why)| format!("{} (with flags): {field}: {why}", args.scenario.display()))?;
    let seed = args.seed.unwrap_or(scenario.seed);
    let options = ServeOptions { time_scale: args.time_scale };
    let mock = Mock::new(&scenario, seed).map_err(|e| e.to_string())?.with_options(options);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    rt.block_on(async move {
        if let Some(host) = args.host_pid {
            end_with_host(host)?;
        }
        let announce = |line: String| {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        };
        if args.stdio {
            let stream = tokio::io::join(tokio::io::stdin(), tokio::io::stdout());
            mock.serve(stream).await.map_err(|e| format!("stdio: {e}"))
        } else if let Some(addr) = args.tcp {
            let listener = tokio::net::TcpListener::bind(&addr).await.map_err(|e| format!("bind {addr}: {e}"))?;
            let local = listener.local_addr().map_err(|e| e.to_string())?;
            if !local.ip().is_loopback() {
                return Err(format!("{local}: serving only on loopback"));
            }
            announce(local.to_string());
            loop {
                let (sock, peer) = listener.accept().await.map_err(|e| e.to_string())?;
                tracing::info!(%peer, "host connected");
                // One host at a time, as on a serial line.
                if let Err(e) = mock.serve(sock).await {
                    tracing::warn!(%peer, "session ended: {e}");
                }
            }
        } else {
            let (path, handle) = puma_mock::spawn_pty(mock, options).map_err(|e| format!("pty: {e}"))?;
            announce(path.display().to_string());
            handle.await.map_err(|e| e.to_string())?.map_err(|e| format!("pty: {e}"))
        }
    })
}
