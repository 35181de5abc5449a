use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use demospeedup_core::awe::{bisect_eta, waypoint_plan, AweConfig};
use demospeedup_core::plan::suggested_chunk;
use demospeedup_core::segment::{window_for_share, window_labels};
use demospeedup_core::{Phase, PlanConfig, PlanSummary, Walk};
use demospeedup_data::read_any;
use rayon::prelude::*;
use serde::Serialize;

use crate::run::{
    read_json, require, write_config, write_json, EntropyFile, EpisodeLabels, EpisodePlanJson,
    LabelsFile, PlanFile, PlanTotals,
};

#[derive(clap::Args)]
pub struct Args {
    /// Run directory holding `labels.json` (with `--phases-from`: where labels.json and plan.json
    /// are written).
    #[arg(long)]
    pub run: PathBuf,
    /// Label with a dataset's recorded phases instead of `labels.json` (the phase oracle: what a
    /// perfect labeller would give), into a new or empty run directory; needs `--proxy-chunk`.
    #[arg(long)]
    pub phases_from: Option<PathBuf>,
    /// With `--phases-from`: swap precision and casual (the inverse oracle: the true precision
    /// frames strided by r_high), the premise test's control.
    #[arg(long, requires = "phases_from")]
    pub invert: bool,
    /// AWE* instead of phases (the waypoint baseline): waypoints of `--dataset`'s action
    /// trajectories with a per-frame error budget from this labelled run's entropy.json, η
    /// bisected to `--awe-speedup`; into a new or empty run directory.
    #[arg(long, conflicts_with = "phases_from", requires = "dataset")]
    pub awe: Option<PathBuf>,
    /// The contact oracle instead of phases: precision = ±`--window` frames around every change
    /// of the object contacts, found by replaying this dataset (recorded by `demospeedup record`)
    /// in the simulator; into a new or empty run directory; needs `--proxy-chunk`.
    #[arg(long, conflicts_with_all = ["phases_from", "awe"])]
    pub contacts_from: Option<PathBuf>,
    /// With `--contacts-from`: the half-width of the precision window in frames.
    #[arg(long, requires = "contacts_from", conflicts_with = "window_share_of", value_parser = |s: &str| super::usize_in(s, 0, 10_000))]
    pub window: Option<usize>,
    /// With `--contacts-from`: choose the window whose precision share is closest to this
    /// labelled run's (labels.json), as the paper's contact oracle matches DemoSpeedup's.
    #[arg(long, requires = "contacts_from")]
    pub window_share_of: Option<PathBuf>,
    /// With `--contacts-from`: the task assets.
    #[arg(long, default_value = "third_party/aloha-assets")]
    pub assets: PathBuf,
    /// With `--awe` or `--auto`: the demonstrations the labels belong to.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Choose r_low / r_high (and, with a simulator, the precision lead) instead of taking them
    /// (README "How good the labels are, and choosing the rates"): every candidate (1 ≤ r_low
    /// ≤ 3 < r_high ≤ 6 at leads 0, 10, 20, 30, 40 frames, and constant 2–6) scored on
    /// `--dataset`, the fastest admissible one picked; the scores and the pick go into
    /// plan.json and auto.json.
    #[arg(long, requires = "dataset", conflicts_with = "awe")]
    pub auto: bool,
    /// With `--auto`: `sim` (replay each accelerated demonstration open loop in the simulator,
    /// high-gain gripper: success within 4 points of the unaccelerated replay and precision
    /// tracking within its 99th percentile) or `demos` (the demonstrator's per-phase speeds
    /// only, for datasets without a simulator). Default: `sim` for datasets recorded by
    /// `demospeedup record`, else `demos`.
    #[arg(long, requires = "auto", value_parser = ["sim", "demos"])]
    pub auto_by: Option<String>,
    /// With `--auto --auto-by sim`: also hold each candidate's precision tracking p99 to this
    /// multiple of the unaccelerated replay's (`1` is the rule as first specified). Off by
    /// default: on `servo-lag` face-heading demonstrations even r_low 1 tracks at 1.3–2× the
    /// reference (the arm enters precision lagging from a rushed casual phase), so `1` admits
    /// nothing (README "How good the labels are, and choosing the rates").
    #[arg(long, requires = "auto", value_parser = super::positive)]
    pub auto_tracking: Option<f64>,
    /// With `--auto --auto-by sim`: `auto` replays each candidate's targets led by the arm's
    /// tracking lag fitted on `--dataset`, `casual` only those of frames the candidate's labels
    /// call casual, as `train --lag-lead` will train them (`replay` as `casual`, the lead it
    /// falls back to; `train` tests the pick); `off` replays the plan's targets as they are.
    #[arg(long, default_value = "off", value_parser = |s: &str| super::parse_kebab::<super::LagLead>(s, &super::LAG_LEADS), requires = "auto")]
    pub lag_lead: super::LagLead,
    /// With `--awe`: the speed-up η is bisected to (waypoints = frames / this).
    #[arg(long, default_value_t = 2.0, requires = "awe", value_parser = super::speedup)]
    pub awe_speedup: f64,
    #[command(flatten)]
    pub options: Options,
}

impl Args {
    /// Planning a labelled run's own labels.json (the last stage of `label` and `demo`).
    pub fn for_run(run: PathBuf, options: Options) -> Self {
        Self {
            run,
            phases_from: None,
            invert: false,
            awe: None,
            dataset: None,
            auto: false,
            auto_by: None,
            auto_tracking: None,
            lag_lead: Default::default(),
            awe_speedup: 2.0,
            contacts_from: None,
            window: None,
            window_share_of: None,
            assets: PathBuf::new(),
            options,
        }
    }
}

/// The plan's settings (also flags of `label`, which ends with this stage).
#[derive(clap::Args, Clone)]
pub struct Options {
    /// Stride in precision phases (1–20).
    #[arg(long, default_value_t = 2, value_parser = |s: &str| super::usize_in(s, 1, super::MAX_STRIDE))]
    pub r_low: usize,
    /// Stride in casual phases (1–20).
    #[arg(long, default_value_t = 4, value_parser = |s: &str| super::usize_in(s, 1, super::MAX_STRIDE))]
    pub r_high: usize,
    /// Target chunk K of the fast policy, 1–1000 (default: K_proxy / realised speed-up,
    /// geometric consistency).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub chunk: Option<usize>,
    /// K of the proxy, 1–1000 (default: the samples' K from entropy.json).
    #[arg(long, value_parser = |s: &str| super::usize_in(s, 1, 1000))]
    pub proxy_chunk: Option<usize>,
    /// `paper` (Algorithm 1), `official-aloha` or `official-bigym` index walks.
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<Walk>(s, &super::WALKS))]
    pub walk: Walk,
    /// Frames before each precision phase that are also walked at r_low (paper walk; 0–1000):
    /// the walk takes an r_high stride only when the next r_high + lead frames are all casual.
    /// `--auto` with a simulator chooses it (README "How good the labels are, and choosing the
    /// rates").
    #[arg(long, default_value_t = 0, value_parser = |s: &str| super::usize_in(s, 0, 1000))]
    pub lead: usize,
}

/// labels.json from a dataset's recorded phases (swapped with `invert`).
fn recorded_phases(dataset: &Path, invert: bool) -> Result<LabelsFile> {
    let ds = read_any(dataset)?;
    let episodes = ds
        .episodes
        .iter()
        .map(|e| {
            let i = e.index;
            let Some(p) = &e.phases else {
                bail!(
                    "{}: field `phase`: expected recorded phases in episode {i}, found none",
                    e.source.display()
                );
            };
            let labels = p
                .iter()
                .map(|&x| match (x, invert) {
                    (Phase::Precision, true) => Phase::Casual,
                    (Phase::Casual, true) => Phase::Precision,
                    (x, false) => x,
                })
                .collect();
            Ok(EpisodeLabels {
                episode: i,
                labels,
                outliers: Vec::new(),
                clusters: Vec::new(),
            })
        })
        .collect::<Result<_>>()?;
    Ok(LabelsFile {
        rule: if invert {
            "inverse-recorded-phases"
        } else {
            "recorded-phases"
        }
        .into(),
        outliers: false,
        episodes,
    })
}

/// `--phases-from` and `--awe` write a whole run of their own.
fn require_empty(run: &Path, flag: &str, sources: &[&Path]) -> Result<()> {
    // Our marker alone is what an earlier failed call left: nothing to overwrite.
    let other = |e: std::io::Result<std::fs::DirEntry>| {
        e.map_or(true, |e| e.file_name() != crate::outdir::MARKER)
    };
    if std::fs::read_dir(run).is_ok_and(|mut d| d.any(other)) {
        bail!(
            "{}: not empty; {flag} writes its own plan.json into a new run directory",
            run.display()
        );
    }
    crate::outdir::prepare(run, crate::outdir::Kind::Run, sources)
}

/// The contact oracle's labels of a recorded dataset, and what chose them (contacts.json).
fn contact_labels(args: &Args, dataset: &Path) -> Result<(LabelsFile, serde_json::Value)> {
    let (task, benchmark) = super::recorded_task(dataset, "--contacts-from")?;
    // As `record` replays: normal gain, the recorded setting.
    let model = super::load_model(&args.assets, task, false, benchmark.dynamics())?;
    let ds = read_any(dataset)?;
    let events: Vec<Vec<bool>> = ds
        .episodes
        .par_iter()
        .map(|e| demospeedup_sim::contact_changes(&model, e))
        .collect::<Result<_, _>>()?;
    let (window, target) = match (args.window, &args.window_share_of) {
        (Some(w), _) => (w, None),
        (None, Some(run)) => {
            let l: LabelsFile = read_json(&require(run, "labels.json", "label")?)?;
            let (p, n) = l.episodes.iter().fold((0usize, 0usize), |(p, n), e| {
                (
                    p + e.labels.iter().filter(|&&x| x == Phase::Precision).count(),
                    n + e.labels.len(),
                )
            });
            let share = p as f64 / n.max(1) as f64;
            (window_for_share(&events, share), Some(share))
        }
        (None, None) => bail!("--contacts-from: pass --window W or --window-share-of LABEL_RUN"),
    };
    let episodes = events
        .iter()
        .zip(&ds.episodes)
        .map(|(e, d)| EpisodeLabels {
            episode: d.index,
            labels: window_labels(e, window),
            outliers: Vec::new(),
            clusters: Vec::new(),
        })
        .collect();
    let changes: Vec<Vec<usize>> = events
        .iter()
        .map(|e| {
            e.iter()
                .enumerate()
                .filter(|(_, &c)| c)
                .map(|(t, _)| t)
                .collect()
        })
        .collect();
    Ok((
        LabelsFile {
            rule: "contact-oracle".into(),
            outliers: false,
            episodes,
        },
        serde_json::json!({"window": window, "matched_share": target, "benchmark": super::kebab_name(benchmark), "changes": changes}),
    ))
}

/// `plan --awe LABEL_RUN --dataset D`: AWE*'s waypoints as a plan (`walk = "awe"`).
fn awe(args: &Args, label_run: &Path, dataset: &Path) -> Result<()> {
    require_empty(&args.run, "--awe", &[label_run, dataset])?;
    let entropy: EntropyFile = read_json(&require(label_run, "entropy.json", "label")?)?;
    let ds = read_any(dataset)?;
    let curves = crate::run::match_episodes(
        &ds,
        &entropy.episodes,
        |e| e.episode,
        &label_run.join("entropy.json"),
    )?;
    let episodes: Vec<(Vec<Vec<f64>>, Vec<f64>)> = ds
        .episodes
        .iter()
        .zip(curves)
        .map(|(e, h)| (super::rows(&e.action), h.entropy.clone()))
        .collect();
    let config = AweConfig::default();
    let (eta, waypoints) = bisect_eta(&episodes, args.awe_speedup, &config)?;
    let frames: usize = episodes.iter().map(|(x, _)| x.len()).sum();
    let steps: usize = waypoints.iter().map(Vec::len).sum();
    let speedup = frames as f64 / steps.max(1) as f64;
    let proxy_chunk = args.options.proxy_chunk.unwrap_or(entropy.chunk);
    let suggested = suggested_chunk(proxy_chunk, speedup);
    let chunk = args.options.chunk.unwrap_or(suggested);
    let plans: Vec<EpisodePlanJson> = waypoints
        .iter()
        .zip(&episodes)
        .enumerate()
        .map(|(i, (w, (x, _)))| {
            let t = x.len();
            let summary = PlanSummary {
                frames: t,
                steps: w.len(),
                speedup: t as f64 / w.len().max(1) as f64,
                mean_stride: t as f64 / w.len().max(1) as f64,
                // AWE* has no phases.
                precision_share: 0.0,
            };
            EpisodePlanJson::new(ds.episodes[i].index, &waypoint_plan(t, w, chunk), summary)
        })
        .collect();
    let file = PlanFile {
        r_low: 0,
        r_high: 0,
        chunk,
        proxy_chunk,
        suggested_chunk: suggested,
        walk: "awe".into(),
        lead: 0,
        auto: None,
        summary: PlanTotals {
            frames,
            steps,
            speedup,
            mean_stride: speedup,
            precision_share: 0.0,
        },
        episodes: plans,
    };
    write_json(&args.run.join("plan.json"), &file)?;
    write_json(
        &args.run.join("awe.json"),
        &serde_json::json!({"eta": eta, "max_gap": config.max_gap, "scale": config.scale, "target_speedup": args.awe_speedup, "waypoints": waypoints}),
    )?;
    #[derive(Serialize)]
    struct Config<'a> {
        awe: &'a Path,
        dataset: &'a Path,
        awe_speedup: f64,
        chunk: usize,
        proxy_chunk: usize,
    }
    write_config(
        &args.run,
        "plan",
        &Config {
            awe: label_run,
            dataset,
            awe_speedup: args.awe_speedup,
            chunk,
            proxy_chunk,
        },
    )?;
    super::record_metrics(
        &args.run,
        "plan",
        serde_json::json!({"speedup": speedup, "eta": eta, "chunk": chunk, "suggested_chunk": suggested, "proxy_chunk": proxy_chunk, "frames": frames, "steps": steps}),
    )?;
    println!(
        "plan: AWE* η {eta:.4} → {steps} waypoints for {frames} frames, speed-up {speedup:.2}×, K = {chunk} (suggested {suggested} from K_proxy {proxy_chunk}) → {}",
        args.run.join("plan.json").display()
    );
    Ok(())
}

/// `--auto`: every candidate's score, and the pick.
fn auto_rates(args: &Args, labels: &LabelsFile, dataset: &Path) -> Result<AutoRates> {
    use demospeedup_core::rates::{
        candidates, candidates_with_leads, pick_or_closest, replay_admissible, velocity_limits,
        velocity_pair, Admission, CandidateScore,
    };
    if args.options.walk != Walk::Paper {
        bail!("--auto: the official walks hard-code r_low 2 and r_high 4; use --walk paper");
    }
    let ds = read_any(dataset)?;
    let phases = &labels.phases_of(&ds, &args.run.join("labels.json"))?[..];
    for (e, p) in ds.episodes.iter().zip(phases) {
        if e.len() != p.len() {
            bail!(
                "{}: episode {} has {} frames, its labels {}",
                dataset.display(),
                e.index,
                e.len(),
                p.len()
            );
        }
    }
    let recorded = super::recorded_task(dataset, "--auto-by sim");
    let by = match args.auto_by.as_deref() {
        Some(b) => b.to_string(),
        None if recorded.is_ok() => "sim".into(),
        None => "demos".into(),
    };
    let config = |r_low, r_high, lead| PlanConfig {
        r_low,
        r_high,
        chunk: 3,
        walk: Walk::Paper,
        lead,
    };
    let speedup = |lo, hi, lead| crate::stages::overall_speedup(phases, &config(lo, hi, lead));
    let (scores, reference) = if by == "sim" {
        let benchmark = recorded?.1;
        let sim = super::replay::Replays::load(&ds, dataset, &args.assets, "--auto-by sim")?;
        // With the lead, each walk's targets as `train --lag-lead` trains them (`replay`: as
        // `casual`, the lead it falls back to; its test runs on the pick).
        let lead = match args.lag_lead {
            super::LagLead::Off => None,
            which => {
                let fits = super::tracking_fit(&ds)?;
                println!("plan: {}", super::tracking_text(&fits));
                Some(super::replay::WalkLead {
                    steps: demospeedup_core::tracking::lead_steps(&fits, ds.action_dim()),
                    states: ds.episodes.iter().map(|e| super::rows(&e.state)).collect(),
                    only: (which != super::LagLead::Auto).then(|| {
                        phases
                            .iter()
                            .map(|p| p.iter().map(|&x| x == Phase::Casual).collect())
                            .collect()
                    }),
                })
            }
        };
        // Replays of each episode's walk: success, and the tracking errors of the steps whose
        // target is precision (all steps with `precision_only` false).
        let replay = |model: &demospeedup_sim::AlohaModel,
                      walks: &[Vec<usize>],
                      precision_only: bool|
         -> Result<(f64, f64)> {
            let results = sim.replay(model, walks, lead.as_ref())?;
            Ok((
                super::replay::success_rate(&results),
                super::replay::tracking_p99(&results, walks, phases, precision_only),
            ))
        };
        let (ref_success, ref_p99) = replay(&sim.normal, &sim.identity(), false)?;
        let grid = candidates_with_leads();
        let pb = crate::progress::bar(grid.len() as u64, "auto rates");
        let mut scores = Vec::new();
        for (lo, hi, lead) in grid {
            let cfg = config(lo, hi, lead);
            let walks: Vec<Vec<usize>> = phases
                .iter()
                .map(|p| {
                    demospeedup_core::plan::walk_from(p, 0, &cfg, usize::MAX)
                        .into_iter()
                        .filter(|&t| t < p.len())
                        .collect()
                })
                .collect();
            let (success, tracking_p99) = replay(&sim.high, &walks, true)?;
            scores.push(CandidateScore {
                r_low: lo,
                r_high: hi,
                lead,
                speedup: speedup(lo, hi, lead),
                admission: Admission::Replay {
                    success,
                    tracking_p99,
                },
                admissible: replay_admissible(
                    success,
                    tracking_p99,
                    ref_success,
                    ref_p99,
                    super::replay::REPLAY_MARGIN,
                    args.auto_tracking,
                ),
            });
            pb.inc(1);
        }
        pb.finish_and_clear();
        (
            scores,
            // With the lead, tracking is measured against the led commands.
            serde_json::json!({"success": ref_success, "tracking_p99": ref_p99, "tracking_bound": args.auto_tracking, "gripper": "normal", "benchmark": super::kebab_name(benchmark), "lag_lead": super::kebab_name(args.lag_lead)}),
        )
    } else {
        if args.lag_lead != super::LagLead::Off {
            bail!(
                "--lag-lead {}: the `demos` rule replays nothing to lead; use --auto-by sim (a dataset recorded by `demospeedup record`) or --lag-lead off",
                super::kebab_name(args.lag_lead)
            );
        }
        // The simulator's replays hold their own rows; the velocity rule needs them here only.
        let actions: Vec<Vec<Vec<f64>>> =
            ds.episodes.iter().map(|e| super::rows(&e.action)).collect();
        let (max_lo, max_hi) = velocity_limits(&actions, phases, 95.0);
        // The rule's own pair is a candidate too: it passes by construction when no grid
        // point does (a demonstrator whose casual motion has little speed headroom).
        let own = velocity_pair(max_lo, max_hi);
        let mut grid = candidates();
        if !grid.contains(&own) {
            grid.push(own);
        }
        let scores = grid
            .into_iter()
            .map(|(lo, hi)| CandidateScore {
                r_low: lo,
                r_high: hi,
                lead: 0,
                speedup: speedup(lo, hi, 0),
                admission: Admission::Velocity {
                    max_r_low: max_lo,
                    max_r_high: max_hi,
                },
                admissible: lo <= max_lo && hi <= max_hi,
            })
            .collect();
        (
            scores,
            serde_json::json!({"quantile": 95.0, "max_r_low": max_lo, "max_r_high": max_hi}),
        )
    };
    let Some((i, fallback)) = pick_or_closest(&scores) else {
        bail!(
            "--auto: no candidate passed the {by} test (reference {reference}); pass --r-low / --r-high"
        );
    };
    if fallback {
        eprintln!(
            "plan --auto: no candidate passed the replay test; taking the most successful, r_low {} r_high {} (auto.json: \"fallback\": true)",
            scores[i].r_low, scores[i].r_high
        );
    }
    Ok(AutoRates {
        by,
        r_low: scores[i].r_low,
        r_high: scores[i].r_high,
        lead: scores[i].lead,
        fallback,
        reference,
        candidates: scores,
    })
}

/// What `--auto` chose and why (in plan.json and auto.json).
#[derive(Serialize, serde::Deserialize, Clone, Debug)]
pub struct AutoRates {
    /// `sim` or `demos`.
    pub by: String,
    pub r_low: usize,
    pub r_high: usize,
    /// The precision lead of the pick (frames).
    #[serde(default)]
    pub lead: usize,
    /// Nothing was admissible: the most successful replay was taken instead.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fallback: bool,
    /// The unaccelerated replay (sim) or the speed rule's limits (demos).
    pub reference: serde_json::Value,
    pub candidates: Vec<demospeedup_core::rates::CandidateScore>,
}

pub fn run(args: Args) -> Result<()> {
    if let (Some(l), Some(d)) = (&args.awe, &args.dataset) {
        return awe(&args, l, d);
    }
    if args.awe.is_some() {
        bail!("--awe: pass --dataset D (the demonstrations the entropy belongs to)");
    }
    let mut contacts = None;
    let labels: LabelsFile = match (&args.phases_from, &args.contacts_from) {
        (_, Some(d)) => {
            require_empty(&args.run, "--contacts-from", &[d])?;
            if args.options.proxy_chunk.is_none() {
                bail!("--contacts-from: pass --proxy-chunk K (the K a proxy would have; there is no entropy.json to take it from)");
            }
            let (labels, c) = contact_labels(&args, d)?;
            contacts = Some(c);
            labels
        }
        (Some(d), None) => {
            require_empty(&args.run, "--phases-from", &[d])?;
            if args.options.proxy_chunk.is_none() {
                bail!("--phases-from: pass --proxy-chunk K (the K a proxy would have; there is no entropy.json to take it from)");
            }
            recorded_phases(d, args.invert)?
        }
        (None, None) => read_json(&require(&args.run, "labels.json", "segment")?)?,
    };
    let proxy_chunk = match args.options.proxy_chunk {
        Some(k) => k,
        None => read_json::<EntropyFile>(&require(&args.run, "entropy.json", "entropy")?)?.chunk,
    };
    let phases: Vec<Vec<_>> = labels.episodes.iter().map(|e| e.labels.clone()).collect();
    let auto = match (&args.dataset, args.auto) {
        (Some(d), true) => Some(auto_rates(&args, &labels, d)?),
        _ => None,
    };
    let (r_low, r_high, lead) = auto.as_ref().map_or(
        (args.options.r_low, args.options.r_high, args.options.lead),
        |a| (a.r_low, a.r_high, a.lead),
    );
    let probe = PlanConfig {
        r_low,
        r_high,
        chunk: 3,
        walk: args.options.walk,
        lead,
    };
    let suggested = crate::stages::fast_chunk(&phases, &probe, proxy_chunk);
    let config = PlanConfig {
        chunk: args.options.chunk.unwrap_or(suggested),
        ..probe
    };
    let plans = crate::stages::plan_all(&phases, &config)?;
    // A new plan replaces the folder's earlier plan and whatever was made from it.
    crate::run::clear_after(&args.run, crate::run::Stage::Segment)?;
    if args.phases_from.is_some() || contacts.is_some() {
        write_json(&args.run.join("labels.json"), &labels)?;
    }
    if let Some(c) = &contacts {
        write_json(&args.run.join("contacts.json"), c)?;
    }
    let frames: usize = plans.iter().map(|(_, s)| s.frames).sum();
    let steps: usize = plans.iter().map(|(_, s)| s.steps).sum();
    let stride_w: f64 = plans
        .iter()
        .map(|(_, s)| s.mean_stride * s.frames as f64)
        .sum();
    let prec_w: f64 = plans
        .iter()
        .map(|(_, s)| s.precision_share * s.frames as f64)
        .sum();
    let totals = PlanTotals {
        frames,
        steps,
        speedup: frames as f64 / steps.max(1) as f64,
        mean_stride: stride_w / frames.max(1) as f64,
        precision_share: prec_w / frames.max(1) as f64,
    };
    let walk = super::kebab_name(args.options.walk);
    if let Some(a) = &auto {
        write_json(&args.run.join("auto.json"), a)?;
    }
    let file = PlanFile {
        r_low,
        r_high,
        chunk: config.chunk,
        proxy_chunk,
        suggested_chunk: suggested,
        walk: walk.clone(),
        lead,
        auto: auto.clone(),
        episodes: labels
            .episodes
            .iter()
            .zip(&plans)
            .map(|(e, (p, s))| EpisodePlanJson::new(e.episode, p, *s))
            .collect(),
        summary: totals,
    };
    write_json(&args.run.join("plan.json"), &file)?;
    #[derive(Serialize)]
    struct Config<'a> {
        phases_from: Option<&'a Path>,
        invert: bool,
        contacts_from: Option<&'a Path>,
        window: Option<usize>,
        r_low: usize,
        r_high: usize,
        chunk: usize,
        proxy_chunk: usize,
        walk: &'a str,
        lead: usize,
        #[serde(skip_serializing_if = "Option::is_none")]
        auto: Option<&'a str>,
    }
    write_config(
        &args.run,
        "plan",
        &Config {
            phases_from: args.phases_from.as_deref(),
            invert: args.invert,
            contacts_from: args.contacts_from.as_deref(),
            window: contacts
                .as_ref()
                .and_then(|c| c["window"].as_u64())
                .map(|w| w as usize),
            r_low,
            r_high,
            chunk: config.chunk,
            proxy_chunk,
            walk: &walk,
            lead,
            auto: auto.as_ref().map(|a| a.by.as_str()),
        },
    )?;
    let t = &file.summary;
    super::record_metrics(
        &args.run,
        "plan",
        serde_json::json!({"r_low": r_low, "r_high": r_high, "lead": lead, "speedup": t.speedup, "mean_stride": t.mean_stride, "precision_share": t.precision_share, "chunk": config.chunk, "suggested_chunk": suggested, "proxy_chunk": proxy_chunk, "frames": t.frames, "steps": t.steps}),
    )?;
    println!(
        "plan: speed-up {:.2}× ({} source frames in {} steps), mean stride {:.2}, precision {:.1} %{}, K = {} (suggested {suggested} from K_proxy {proxy_chunk}) → {}",
        t.speedup,
        t.frames,
        t.steps,
        t.mean_stride,
        100.0 * t.precision_share,
        if lead > 0 {
            format!(", lead {lead} frames")
        } else {
            String::new()
        },
        config.chunk,
        args.run.join("plan.json").display()
    );
    Ok(())
}
