use std::path::PathBuf;

use std::fmt::Write as _;

use anyhow::Result;
use demospeedup_data::read_any;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset: ACT/ALOHA HDF5 folder, LeRobot v3.0/v2.1 folder, or robomimic .hdf5 file.
    pub dataset: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let ds = read_any(&args.dataset)?;
    let lengths: Vec<usize> = ds.episodes.iter().map(|e| e.len()).collect();
    let stats = ds.stats();
    let first = &ds.episodes[0];
    let cameras: Vec<String> = first
        .cameras
        .iter()
        .map(|c| format!("{} {}x{}", c.name, c.width, c.height))
        .collect();
    let extras: Vec<String> = first
        .extra
        .iter()
        .map(|f| format!("{} [{}]", f.name, f.values.cols))
        .collect();
    let report = serde_json::json!({
        "path": ds.root, "format": ds.format, "fps": ds.fps, "robot": ds.robot, "tasks": ds.tasks,
        "episodes": lengths.len(), "total_frames": ds.total_frames(),
        "length_min": lengths.iter().min(), "length_max": lengths.iter().max(),
        "length_mean": ds.total_frames() as f64 / lengths.len() as f64,
        "state_dim": ds.state_dim(), "action_dim": ds.action_dim(), "extra_features": extras, "cameras": cameras,
        "phase_labels": first.phases.is_some(),
        "stats": stats,
    });
    if args.json {
        return super::print(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    let mut text = String::new();
    let _ = writeln!(text, "dataset   {}", ds.root.display());
    let _ = writeln!(
        text,
        "format    {:?}   fps {}   robot {}",
        ds.format,
        ds.fps,
        ds.robot.as_deref().unwrap_or("-")
    );
    let _ = writeln!(
        text,
        "episodes  {}   frames {}   length min/mean/max {}/{:.1}/{}",
        lengths.len(),
        ds.total_frames(),
        report["length_min"],
        report["length_mean"].as_f64().unwrap_or(0.0),
        report["length_max"]
    );
    let _ = writeln!(
        text,
        "state     {} dims   action {} dims   phase labels {}",
        ds.state_dim(),
        ds.action_dim(),
        if first.phases.is_some() { "yes" } else { "no" }
    );
    let _ = writeln!(
        text,
        "extras    {}",
        if extras.is_empty() {
            "-".into()
        } else {
            extras.join(", ")
        }
    );
    let _ = writeln!(
        text,
        "cameras   {}",
        if cameras.is_empty() {
            "-".into()
        } else {
            cameras.join(", ")
        }
    );
    if !ds.tasks.is_empty() {
        let _ = writeln!(text, "tasks     {}", ds.tasks.join(" | "));
    }
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:+.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(text, "action mean  {}", fmt(&stats.action.mean));
    let _ = writeln!(
        text,
        "action std   {}  (clipped to [1e-2, 10])",
        fmt(&stats.action.std)
    );
    let _ = writeln!(text, "action min   {}", fmt(&stats.action.min));
    let _ = writeln!(text, "action max   {}", fmt(&stats.action.max));
    let _ = writeln!(text, "state mean   {}", fmt(&stats.state.mean));
    let _ = writeln!(text, "state std    {}", fmt(&stats.state.std));
    super::print(&text)
}
