use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use demospeedup_core::{
    closing_coverage, gripper_closings, guard_closings, GripperCloses, HdbscanConfig,
    IsolationForestConfig, PrecisionRule, SegmentConfig, MISSED_CLOSING,
};
use demospeedup_data::{read_any, Dataset};
use serde::Serialize;

use crate::run::{
    read_json, require, write_config, write_json, EntropyFile, EpisodeLabels, LabelsFile,
};

#[derive(clap::Args)]
pub struct Args {
    /// Run directory holding `entropy.json`.
    #[arg(long)]
    pub run: PathBuf,
    /// `paper` (mean z-entropy < 0), `official-aloha` (any < 0, first 50 frames casual),
    /// `official-bigym` (≤ 25-frame pieces, any < 1).
    #[arg(long, default_value = "paper", value_parser = |s: &str| super::parse_kebab::<PrecisionRule>(s, &super::RULES))]
    pub rule: PrecisionRule,
    /// Outlier cleaning: `auto` (what the rule's code does: ALOHA none, else Isolation Forest),
    /// `isolation-forest`, or `none`.
    #[arg(long, default_value = "auto")]
    pub outliers: String,
    /// Isolation Forest contamination.
    #[arg(long, default_value_t = 0.1, value_parser = super::contamination)]
    pub contamination: f64,
    /// Isolation Forest trees.
    #[arg(long, default_value_t = 100, value_parser = |s: &str| super::usize_in(s, 1, 10000))]
    pub trees: usize,
    /// HDBSCAN min_cluster_size.
    #[arg(long, default_value_t = 5, value_parser = |s: &str| super::usize_in(s, 2, 100000))]
    pub min_cluster_size: usize,
    /// HDBSCAN min_samples (neighbours excluding the point, as Python's hdbscan).
    #[arg(long, default_value_t = 5, value_parser = |s: &str| super::usize_in(s, 1, 100000))]
    pub min_samples: usize,
    /// Seed of the Isolation Forest (episode i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frames before each precision phase also labelled precision (0: the paper's labels).
    #[arg(long, default_value_t = 0, value_parser = super::anticipate)]
    pub anticipate: usize,
    /// The rule's z-entropy cut: a cluster is precision when its mean (`paper`) or any member
    /// (`official-*`) of the cleaned, z-scored entropy lies below it (default: the rule's own,
    /// 0, or 1 for `official-bigym`).
    #[arg(long = "precision-cut", allow_hyphen_values = true, value_parser = super::z_cut)]
    pub cut: Option<f64>,
    /// Temporal smoothing after the rule: `none` (the paper's labels) or `GAP,MIN` — casual
    /// gaps of ≤ GAP frames between precision frames closed, then precision runs of < MIN
    /// frames made casual (`label --smoothing auto` uses 10,30 with `relative`).
    #[arg(long, default_value = "none", value_parser = smoothing_lengths)]
    pub smoothing: super::SmoothingArg,
    /// A dataset with ground-truth phases, to score the labels and draw the truth in the plots.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// The gripper guard, last: every frame from W frames before each closing of a gripper (its
    /// command moving the closing way, from `--dataset`) to the closing's end becomes precision
    /// (0: off, the paper's labels).
    #[arg(long, default_value_t = 0, value_parser = super::anticipate)]
    pub gripper_guard: usize,
    /// The labelled demonstrations, whose gripper commands the guard reads; with or without it,
    /// the metrics then say how much of each closing the labels mark precision (`label` passes
    /// its own dataset when it names its grippers).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
}

/// The dataset at `path`, and per episode of entropy.json (in its order) the index of the
/// dataset's episode with that id: every labelled episode matched, each once, with as many
/// frames as its entropy curve. A dataset with more episodes (a shard or a subset labelled) is
/// fine. One reading serves `--truth` and `--dataset` when they name the same folder.
fn matched(path: &Path, entropy: &EntropyFile) -> Result<(Dataset, Vec<usize>)> {
    let ds = read_any(path)?;
    let mut by_id: std::collections::HashMap<usize, usize> = ds
        .episodes
        .iter()
        .enumerate()
        .map(|(i, e)| (e.index, i))
        .collect();
    let mut index = Vec::with_capacity(entropy.episodes.len());
    for e in &entropy.episodes {
        let i = by_id.remove(&e.episode).with_context(|| {
            format!(
                "{}: no episode {} (entropy.json has it)",
                path.display(),
                e.episode
            )
        })?;
        let frames = ds.episodes[i].len();
        if frames != e.entropy.len() {
            bail!(
                "{}: episode {}: {frames} frames, but entropy.json has {} for it",
                path.display(),
                e.episode,
                e.entropy.len()
            );
        }
        index.push(i);
    }
    Ok((ds, index))
}

/// Why a dataset cannot serve the gripper guard (`segment` and `label` say it alike).
pub const NO_GRIPPER: &str = "the dataset does not say which action dimensions command a gripper (no action names with `gripper`, not ALOHA's or robomimic's layout)";

/// Per labelled episode, its grippers' closings (the guard, and how many the labels find): the
/// dataset's gripper dimensions (`Dataset::gripper_dims`; None when it names none), closing
/// the way its format's commands do (robomimic's rise, the others' fall).
fn closings(ds: &Dataset, index: &[usize]) -> Option<Vec<Vec<(usize, usize)>>> {
    let dims = ds.gripper_dims()?;
    let closes = match ds.format {
        demospeedup_data::Format::Robomimic => GripperCloses::Rises,
        _ => GripperCloses::Falls,
    };
    Some(
        index
            .iter()
            .map(|&i| {
                let action = &ds.episodes[i].action;
                let mut all = Vec::new();
                for &dim in &dims {
                    let command: Vec<f64> = (0..action.rows)
                        .map(|t| f64::from(action.row(t)[dim]))
                        .collect();
                    all.extend(gripper_closings(&command, closes));
                }
                all
            })
            .collect(),
    )
}

/// `segment --smoothing`: the lengths or `none` (no `auto`: `segment` names its settings).
fn smoothing_lengths(text: &str) -> Result<super::SmoothingArg, String> {
    match super::smoothing(text) {
        Ok(super::SmoothingArg::Auto) => {
            Err("`auto` is `label`'s (it knows the estimator); give `none` or GAP,MIN".into())
        }
        Ok(s) => Ok(s),
        Err(_) => Err(format!(
            "expected `none` or GAP,MIN frames such as `10,30`, found `{text}`"
        )),
    }
}

pub fn run(args: Args) -> Result<()> {
    let smoothing = match args.smoothing {
        super::SmoothingArg::Fixed(s) => Some(s),
        super::SmoothingArg::Off | super::SmoothingArg::Auto => None,
    };
    let entropy: EntropyFile = read_json(&require(&args.run, "entropy.json", "entropy")?)?;
    let use_if = match args.outliers.as_str() {
        "auto" => args.rule.default_outliers(),
        "isolation-forest" => true,
        "none" => false,
        o => bail!("--outliers: expected auto, isolation-forest or none, found `{o}`"),
    };
    let config = SegmentConfig {
        outliers: use_if.then_some(IsolationForestConfig {
            n_trees: args.trees,
            contamination: args.contamination,
            seed: args.seed,
            ..Default::default()
        }),
        hdbscan: HdbscanConfig {
            min_cluster_size: args.min_cluster_size,
            min_samples: args.min_samples,
        },
        rule: args.rule,
        anticipation: args.anticipate,
        cut: args.cut,
        smoothing,
    };
    // Matched by episode id, and every labelled episode scored: a truth that does not cover
    // the labelled frames is an error, not a missing score.
    let truth_ds = args
        .truth
        .as_ref()
        .map(|p| matched(p, &entropy))
        .transpose()?;
    let truth = match (&args.truth, &truth_ds) {
        (Some(p), Some((ds, index))) => Some(
            index
                .iter()
                .zip(&entropy.episodes)
                .map(|(&i, e)| {
                    let ph = ds.episodes[i].phases.clone().with_context(|| {
                        format!(
                            "{}: episode {}: field `phase`: expected recorded phases, found none",
                            p.display(),
                            e.episode
                        )
                    })?;
                    Ok(Some(ph))
                })
                .collect::<Result<Vec<_>>>()?,
        ),
        _ => None,
    };
    // The grippers' closings, from `--dataset`: for the guard, and to say how many of them the
    // labels find. Without the guard, a dataset that names no gripper only goes unreported.
    let closings = match &args.dataset {
        None if args.gripper_guard > 0 => bail!(
            "--gripper-guard: needs --dataset (the demonstrations whose gripper commands it reads)"
        ),
        None => None,
        Some(d) => {
            let read;
            let (ds, index) = if args.truth.as_ref() == Some(d) {
                truth_ds.as_ref().context("--truth was read")?
            } else {
                read = matched(d, &entropy)?;
                &read
            };
            match closings(ds, index) {
                None if args.gripper_guard > 0 => {
                    bail!("{}: --gripper-guard: {NO_GRIPPER}", d.display())
                }
                c => c,
            }
        }
    };
    let curves: Vec<Vec<f64>> = entropy.episodes.iter().map(|e| e.entropy.clone()).collect();
    let mut segs = crate::stages::segment_all(&curves, &config)?;
    // Measured before the guard, which labels every closing.
    let closing_shares: Option<Vec<f64>> = closings.as_ref().map(|all| {
        segs.iter()
            .zip(all)
            .flat_map(|(s, c)| closing_coverage(&s.labels, c))
            .collect()
    });
    if let (Some(all), true) = (&closings, args.gripper_guard > 0) {
        for (s, c) in segs.iter_mut().zip(all) {
            guard_closings(&mut s.labels, c, args.gripper_guard);
        }
    }
    let rule = super::kebab_name(args.rule);
    crate::run::clear_after(&args.run, crate::run::Stage::Segment)?;
    std::fs::create_dir_all(args.run.join("plots"))?;
    let pb = crate::progress::bar(segs.len() as u64, "plots");
    let mut f1s = Vec::new();
    let mut aucs = Vec::new();
    let mut coverage = crate::stages::TruthCoverage::default();
    for (k, (e, s)) in entropy.episodes.iter().zip(&segs).enumerate() {
        let tr = truth.as_ref().and_then(|t| t[k].as_deref());
        if let Some(t) = tr {
            if t.len() == s.labels.len() {
                f1s.push(crate::stages::precision_f1(&s.labels, t));
                coverage.add(&s.labels, t);
                aucs.extend(crate::stages::precision_auc(&e.entropy, t));
            }
        }
        let title = format!(
            "episode {} — entropy ({}), precision (green) / casual (red){}",
            e.episode,
            entropy.estimator,
            if tr.is_some() { ", truth below" } else { "" }
        );
        crate::plot::entropy_plot(
            &args.run.join(format!("plots/episode_{}.png", e.episode)),
            &title,
            &s.z_entropy,
            &s.labels,
            &s.outliers,
            tr,
            (!e.spread.is_empty())
                .then(|| demospeedup_core::stats::zscore(&e.spread))
                .as_deref(),
        )?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let file = LabelsFile {
        rule: rule.clone(),
        outliers: use_if,
        episodes: entropy
            .episodes
            .iter()
            .zip(&segs)
            .map(|(e, s)| EpisodeLabels {
                episode: e.episode,
                labels: s.labels.clone(),
                outliers: (0..s.outliers.len()).filter(|&i| s.outliers[i]).collect(),
                clusters: s.clusters.clone(),
            })
            .collect(),
    };
    write_json(&args.run.join("labels.json"), &file)?;
    #[derive(Serialize)]
    struct Config<'a> {
        rule: &'a str,
        outliers: bool,
        contamination: f64,
        trees: usize,
        min_cluster_size: usize,
        min_samples: usize,
        seed: u64,
        #[serde(skip_serializing_if = "demospeedup_core::is_default")]
        anticipate: usize,
        #[serde(skip_serializing_if = "Option::is_none")]
        precision_cut: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        smoothing: Option<String>,
        #[serde(skip_serializing_if = "demospeedup_core::is_default")]
        gripper_guard: usize,
    }
    // `GAP,MIN` as the flag takes it, for the config and the metrics (absent when off).
    let smoothing_text = smoothing.map(|s| super::SmoothingArg::arg(Some(s)));
    write_config(
        &args.run,
        "segment",
        &Config {
            rule: &rule,
            outliers: use_if,
            contamination: args.contamination,
            trees: args.trees,
            min_cluster_size: args.min_cluster_size,
            min_samples: args.min_samples,
            seed: args.seed,
            anticipate: args.anticipate,
            precision_cut: args.cut,
            smoothing: smoothing_text.clone(),
            gripper_guard: args.gripper_guard,
        },
    )?;
    let frames: usize = segs.iter().map(|s| s.labels.len()).sum();
    let precision: usize = segs
        .iter()
        .map(|s| {
            s.labels
                .iter()
                .filter(|&&p| p == demospeedup_core::Phase::Precision)
                .count()
        })
        .sum();
    let closings_found = closing_shares.as_ref().map(|v| {
        let missed = v.iter().filter(|&&c| c < MISSED_CLOSING).count();
        let labelled = v.iter().sum::<f64>() / v.len().max(1) as f64;
        (v.len(), labelled, missed)
    });
    let mean_f1 = (!f1s.is_empty()).then(|| f1s.iter().sum::<f64>() / f1s.len() as f64);
    let mean_auc = (!aucs.is_empty()).then(|| aucs.iter().sum::<f64>() / aucs.len() as f64);
    super::record_metrics(
        &args.run,
        "segment",
        serde_json::json!({"rule": rule, "precision_cut": args.rule.effective_cut(args.cut), "anticipate": args.anticipate, "smoothing": smoothing_text, "gripper_guard": (args.gripper_guard > 0).then_some(args.gripper_guard), "frames": frames, "precision_share": precision as f64 / frames.max(1) as f64, "precision_f1_vs_truth": mean_f1, "per_episode_f1": f1s, "entropy_auc_vs_truth": mean_auc, "truth_coverage": (!f1s.is_empty()).then(|| coverage.to_json()), "gripper_closings": closings_found.map(|(n, labelled, missed)| serde_json::json!({"closings": n, "labelled_before_guard": labelled, "missed_before_guard": missed}))}),
    )?;
    print!(
        "segment: {} episodes, precision share {:.1} % ({rule}{}{}{}{}{})",
        segs.len(),
        100.0 * precision as f64 / frames.max(1) as f64,
        args.cut.map_or(String::new(), |z| format!(" below z {z}")),
        if use_if { ", isolation forest" } else { "" },
        smoothing.map_or(String::new(), |s| format!(
            ", gaps ≤ {} closed, runs < {} dropped",
            s.close_gap, s.min_precision
        )),
        if args.anticipate > 0 {
            format!(", {} frames ahead", args.anticipate)
        } else {
            String::new()
        },
        if args.gripper_guard > 0 {
            format!(", gripper guard {} frames", args.gripper_guard)
        } else {
            String::new()
        }
    );
    if let Some(f) = mean_f1 {
        print!(", precision F1 vs truth {f:.3}");
    }
    if let Some(a) = mean_auc {
        print!(", entropy AUC {a:.3}");
    }
    println!(" → {}", args.run.join("labels.json").display());
    if let Some(c) = coverage.summary() {
        println!("segment: {c}");
    }
    if let Some((n, labelled, missed)) = closings_found {
        println!(
            "segment: {n} gripper closings, {:.0} % of their frames labelled precision{}, {missed} missed (< {:.0} %){}",
            100.0 * labelled,
            if args.gripper_guard > 0 { " before the guard" } else { "" },
            100.0 * MISSED_CLOSING,
            if missed > 0 && args.gripper_guard == 0 {
                "; `--gripper-guard 30` would label them"
            } else {
                ""
            }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::smoothing_lengths;
    use crate::cmd::SmoothingArg;

    #[test]
    fn segment_smoothing_takes_lengths_or_none_and_never_offers_auto() {
        assert_eq!(smoothing_lengths("none"), Ok(SmoothingArg::Off));
        assert!(matches!(
            smoothing_lengths("10,30"),
            Ok(SmoothingArg::Fixed(_))
        ));
        assert!(smoothing_lengths("auto").unwrap_err().contains("`label`'s"));
        for bad in ["10", "a,b", ""] {
            let e = smoothing_lengths(bad).unwrap_err();
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains("10,30"),
                "{e}"
            );
            assert!(!e.contains("`auto`"), "{e}");
        }
    }
}
