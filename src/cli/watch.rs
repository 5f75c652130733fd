//! `idr watch RUN`: follows a training run from another terminal — prints RUN/eval.csv's rows
//! as they arrive (seconds, step, PSNR, mask IoU, Chamfer) and redraws RUN/eval.png after each
//! new one, until the run has evaluated its last step (`train.steps` of RUN/config.toml), or
//! once with `--once`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;
use idr::config::RunConfig;
use idr::error::{Error, Result};
use idr::eval::curves::plot_eval_curves;
use idr::eval::eval_csv::{read_eval_csv, EvalRow};
use idr::eval::periodic::summary_of;

#[derive(Args)]
pub struct WatchArgs {
    /// Run folder (of `idr train`, going or finished).
    pub run: PathBuf,
    /// Seconds between looks at RUN/eval.csv.
    #[arg(long, default_value_t = 10.0)]
    pub interval: f64,
    /// Print what is there, draw RUN/eval.png once and stop.
    #[arg(long)]
    pub once: bool,
}

/// Redraws RUN/eval.png from `rows` through a temporary file (the trainer may draw it too).
fn redraw(run: &Path, rows: &[EvalRow]) -> Result<()> {
    let name = run
        .file_name()
        .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    let tmp = run.join("eval.watch.png");
    plot_eval_curves(&tmp, &[(name, rows.to_vec())])?;
    let path = run.join("eval.png");
    std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))
}

pub fn run(args: WatchArgs) -> Result<()> {
    if !(args.interval > 0.0 && args.interval.is_finite()) {
        return Err(Error::Invalid("--interval must be > 0 seconds".into()));
    }
    let config_path = args.run.join("config.toml");
    if !config_path.is_file() {
        return Err(Error::data(
            &args.run,
            "not a run folder of `idr train` (no config.toml)",
        ));
    }
    let steps = RunConfig::load(&config_path)?.train.steps;
    let csv = args.run.join("eval.csv");
    let mut printed = 0;
    let mut waiting_said = false;
    loop {
        let rows = if csv.is_file() {
            read_eval_csv(&csv)?
        } else if args.once {
            return Err(Error::data(
                &csv,
                "no evaluations yet (train.eval_seconds = 0, or the run has not evaluated)",
            ));
        } else {
            if !waiting_said {
                println!("waiting for {} …", csv.display());
                waiting_said = true;
            }
            Vec::new()
        };
        // A resumed run may have dropped rows of a lost interval: print from where they differ.
        printed = printed.min(rows.len());
        if rows.len() > printed {
            if printed == 0 {
                println!("{:>9} {:>8}  latest figures", "seconds", "step");
            }
            for row in &rows[printed..] {
                println!("{:>9.1} {:>8}  {}", row.seconds, row.step, summary_of(row));
            }
            printed = rows.len();
            redraw(&args.run, &rows)?;
        }
        let done = rows.last().is_some_and(|r| r.step >= steps);
        if args.once || done {
            if done {
                println!("the run has evaluated its last step ({steps})");
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_secs_f64(args.interval));
    }
}
