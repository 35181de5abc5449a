//! `demospeedup`: entropy-guided demonstration acceleration (DemoSpeedup, CoRL 2025).
//! The binary only parses arguments and calls one `cmd::<name>::run`; the method lives in
//! `demospeedup-core`, the formats in `demospeedup-data`.

mod cells;
mod cmd;
mod outdir;
mod plot;
mod progress;
mod report;
mod run;
mod shard;
mod stages;
mod synthetic;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Accelerate imitation-learned robot policies by entropy-guided demonstration acceleration.
#[derive(Parser)]
#[command(name = "demospeedup", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show a dataset's format, episodes, lengths, fps, features and statistics.
    Inspect(cmd::inspect::Args),
    /// Per-frame action entropy from a proxy policy's samples (`episode_<i>.npy`, [T, N, K, A]).
    Entropy(cmd::entropy::Args),
    /// Clean the entropy curves, cluster them, and label frames precision (0) / casual (1).
    Segment(cmd::segment::Args),
    /// Each frame's accelerated target chunk from the labels (Algorithm 1).
    Plan(cmd::plan::Args),
    /// Write the accelerated dataset (replicate-before-downsample) as ACT HDF5 or LeRobot v3.0.
    Export(cmd::export::Args),
    /// The paper's comparison: baselines, oracles and ablations over seeds, with paired statistics.
    Compare(cmd::compare::Args),
    /// Studies of the method's parts (`study labels`: labels against the recorded phases).
    #[command(subcommand)]
    Study(cmd::study::Study),
    /// Record ALOHA demonstrations (human-style or scripted) with ground-truth phases.
    Record(cmd::record::Args),
    /// Train ACT on demonstrations (the proxy), or on a plan's accelerated chunks (the fast policy).
    Train(cmd::train::Args),
    /// Label a dataset with a trained proxy: N prior samples per frame → entropy → segments → plan.
    Label(cmd::label::Args),
    /// Evaluate a policy in the ALOHA simulator (success rate, episode length).
    Eval(cmd::eval::Args),
    /// The main job: record → train proxy → label → plan → train fast policy → evaluate both → report.
    Run(cmd::pipeline::Args),
    /// The pipeline without a policy, on generated data: demonstrations + proxy samples → entropy → segment → plan → export.
    Demo(cmd::demo::Args),
    /// Which moments limit a task's speed: demonstrations replayed time-compressed per phase and stage.
    SpeedTest(cmd::speed_test::Args),
    /// Time entropy + segment + plan on synthetic samples (BENCHMARKS.md).
    Bench(cmd::bench::Args),
    /// Time the simulator's control step, physics only (BENCHMARKS.md).
    BenchSim(cmd::bench_sim::Args),
}

fn main() -> ExitCode {
    // SVT-AV1 prints its configuration banner to stderr for every video it opens; keep it to
    // errors unless the user asked for more (set before any thread starts).
    if std::env::var_os("SVT_LOG").is_none() {
        std::env::set_var("SVT_LOG", "1");
    }
    demospeedup_policy::keep_freed_memory();
    demospeedup_data::quiet_contained_panics();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Entropy(a) => cmd::entropy::run(a),
        Command::Segment(a) => cmd::segment::run(a),
        Command::Plan(a) => cmd::plan::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Record(a) => cmd::record::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Label(a) => cmd::label::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Run(a) => cmd::pipeline::check(&a).and_then(|()| cmd::pipeline::run(a)),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Study(s) => cmd::study::run(s),
        Command::Demo(a) => cmd::demo::run(a),
        Command::SpeedTest(a) => cmd::speed_test::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::BenchSim(a) => cmd::bench_sim::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
