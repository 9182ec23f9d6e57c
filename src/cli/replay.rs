//! `probecal replay CAPTURE --log LOG`: re-runs a captured session — the agent
//! against the capture's controller bytes, then the identifier — and shows that
//! the touches and the identified parameters are those of the original run.

use std::io::Write;
use super::collect::{LineArgs, controller_clock, prepare, session_clock};
use super::{CliError, Exit};
use crate::agent::collect::{Collection, MemorySink, collect};
use crate::agent::plan::Plan;
use crate::agent::reach::NominalReach;
use crate::identify::{PlaneModel, PlaneOptions, SolveOptions, identify_touches};
use crate::kinematics::ParamSet;
use crate::kinematics::presets::puma560_probe;
use crate::link::capture::CaptureFile;
use crate::link::val2::{Link, LinkConfig};
use crate::link::replay::{Pace, Replay};
use crate::touch::log::read_log;
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session's capture (written with --capture).
    pub capture: PathBuf,
    /// The touch log the session wrote: its header holds the plan, its touches
    /// are what the replay must reproduce.
    #[arg(long)]
    pub log: PathBuf,
    /// Serve the controller's bytes at the recorded pace (default: as fast as possible).
    #[arg(long)]
    pub realtime: bool,
    /// The first touch index of the captured session (a resumed session starts later).
    #[arg(long, default_value_t = 0)]
    pub first: u64,
}

pub fn run(args: ReplayArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let capture = CaptureFile::load(&args.capture).map_err(CliError::bad_input)?;
    // A damaged line ends the capture (protocols/capture.md): what is before
    // it replays, and a replay that falls short is blamed on the damage, by
    // its line, not on the agent.
    let damage = capture.damage.clone();
    if let Some(d) = &damage {
        note!("warning: {d}; the {} records before it are replayed, the session after it is lost", capture.records.len());
    }
    let damaged = |what: String| -> anyhow::Error {
        let d = damage.as_ref().expect("called only for a damaged capture");
        CliError::bad_input(anyhow::anyhow!("{d}: the capture is damaged there, so the session after it cannot be replayed ({what})")).with_hint("replay a capture whose records are whole, or compare only the touches before the damage").into()
    };
    let log = read_log::<Plan>(&args.log).map_err(CliError::bad_input)?;
    let Some(plan) = log.header.plan.clone() else {
        let why = log.warnings.first().map_or("it records no plan".to_string(), |w| w.clone());
        return Err(CliError::bad_input(anyhow::anyhow!("{}: the header holds no plan to replay: {why}", args.log.display())).with_hint("replay a log that probecal collect or probecal run wrote").into());
    };
    let power_on = log.header.source.line().is_some_and(|l| l.power_on);
    let baud = capture.header.serial.as_ref().map_or(9600, |s| s.baud);
    let pace = if args.realtime { Pace::Realtime } else { Pace::AsFastAsPossible };
    let started = std::time::Instant::now();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (sink, divergence, ended) = rt.block_on(async {
        let (replay, handle) = Replay::new(&capture, pace);
        let mut link = Link::connect(replay, format!("replay of {}", args.capture.display()), LinkConfig { baud, ..LinkConfig::default() }).await.map_err(CliError::controller)?;
        prepare(&mut link, &LineArgs { baud, power_on, capture: None }).await?;
        let reach = NominalReach::new(puma560_probe(), plan.tool, None);
        let mut sink = MemorySink::default();
        let stop = AtomicBool::new(false);
        // The session read the controller's clock around the collection
        // (`collect_on`'s callers): so does its replay.
        let clock = controller_clock(&mut link).await;
        let report = match collect(&Collection::new(&plan, &reach, &stop), args.first, &mut link, &mut sink).await {
            Ok(r) => r,
            Err(e) if damage.is_some() => return Err(damaged(e.to_string())),
            Err(e) => anyhow::bail!("{e}"),
        };
        session_clock(clock, &report, &mut link).await;
        anyhow::Ok((sink, handle.divergence(), report.ended))
    })?;
    if let Some(d) = divergence {
        if damage.is_some() {
            return Err(damaged(d.to_string()));
        }
        return Err(CliError::bad_input(anyhow::anyhow!("{d}")).with_hint("the agent no longer sends what it sent in the captured session: the plan, the probecal version or the capture differ").into());
    }
    let original: Vec<_> = log.touches.iter().filter(|t| t.index >= args.first).cloned().collect();
    writeln!(results, "replayed {} touches in {:.2} s of wall time", sink.touches.len(), started.elapsed().as_secs_f64())?;
    // A session that ended on a fault (power lost, a collision, the process
    // killed: its capture ends there) wrote only its own touches; the log may
    // go on with a later session's (`--resume`). Those are not this capture's
    // to reproduce.
    // (Not a damaged capture's: its end is the damage, not the session's.)
    let fault = match &ended {
        crate::agent::collect::Ended::Fault(f) if damage.is_none() => Some(f.to_string()),
        _ => None,
    };
    let original: Vec<_> = if let Some(fault) = fault.filter(|_| sink.touches.len() < original.len() && original[..sink.touches.len()] == sink.touches[..]) {
        writeln!(results, "the captured session ended on a fault after {} touches ({fault}); the log's {} later touches are a later session's", sink.touches.len(), original.len() - sink.touches.len())?;
        original[..sink.touches.len()].to_vec()
    } else {
        original
    };
    if let Some(k) = (0..original.len().max(sink.touches.len())).find(|&k| original.get(k) != sink.touches.get(k)) {
        // As the log writes a touch, not as Rust prints one.
        let show = |t: Option<&crate::touch::Touch>| t.map_or("none (the session ended before it)".to_string(), |t| serde_json::to_string(t).expect("touches serialise"));
        writeln!(results, "touch log differs at position {k}: original {}, replayed {}", show(original.get(k)), show(sink.touches.get(k)))?;
        if damage.is_some() {
            return Err(damaged(format!("{} of the log's {} touches replayed", sink.touches.len(), original.len())));
        }
        return Ok(Exit::Failure);
    }
    writeln!(results, "touch log identical: {} touches", original.len())?;
    // The identifier on both touch sets: the same touches must give the same
    // parameters, to the last bit.
    let identify = |touches: Vec<crate::touch::Touch>| {
        let set = log.touch_set().with_touches(touches);
        let planes = PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm };
        identify_touches(&puma560_probe(), &ParamSet::probe_position(), &set, &planes, &SolveOptions::default())
    };
    match (identify(original), identify(sink.touches)) {
        (Ok(a), Ok(b)) if a.errors == b.errors => writeln!(results, "identified parameters identical ({} parameters)", a.errors.values.len())?,
        (Ok(_), Ok(_)) => {
            writeln!(results, "identified parameters differ")?;
            return Ok(Exit::Failure);
        }
        (Err(e), _) | (_, Err(e)) => writeln!(results, "identification not compared: {e}")?,
    }
    Ok(Exit::Success)
}
