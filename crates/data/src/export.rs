//! Materialising an accelerated dataset (replicate-before-downsample) for loaders that read a
//! chunk as consecutive frames. See `demospeedup_core::plan::replicate_before_downsample`.

use demospeedup_core::{replicate_before_downsample, PlanConfig};

use crate::error::DataError;
use crate::{Dataset, Episode, Feature, Phase, Provenance};

/// Counts of what an export produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ExportSummary {
    /// Source episodes.
    pub source_episodes: usize,
    /// Source frames.
    pub source_frames: usize,
    /// Accelerated episodes written (several walks per source episode).
    pub episodes: usize,
    /// Frames written; more than the source where walks merge and repeat frames.
    pub frames: usize,
}

/// Builds the accelerated dataset: for each source episode and its labels, one episode per
/// walk. Observations (state, extras, cameras) are those of the walk's observation frames;
/// actions those of its targets; phase labels, where present, follow the observation frame.
pub fn accelerate(
    ds: &Dataset,
    labels: &[Vec<Phase>],
    config: &PlanConfig,
) -> Result<(Dataset, ExportSummary), DataError> {
    if labels.len() != ds.episodes.len() {
        return Err(DataError::invalid(
            &ds.root,
            "labels",
            format!("{} episodes (as the dataset)", ds.episodes.len()),
            labels.len(),
        ));
    }
    let mut episodes = Vec::new();
    for (ep, lab) in ds.episodes.iter().zip(labels) {
        if lab.len() != ep.len() {
            return Err(DataError::invalid(
                &ep.source,
                "labels",
                format!("{} labels (the episode's frames)", ep.len()),
                lab.len(),
            ));
        }
        let walks = replicate_before_downsample(lab, config).map_err(|e| {
            DataError::invalid(&ds.root, "plan", "a plan the export can materialise", e)
        })?;
        for w in walks {
            episodes.push(Episode {
                index: episodes.len(),
                state: ep.state.select_rows(&w.observations),
                action: ep.action.select_rows(&w.actions),
                extra: ep
                    .extra
                    .iter()
                    .map(|f| Feature {
                        name: f.name.clone(),
                        values: f.values.select_rows(&w.observations),
                    })
                    .collect(),
                cameras: ep
                    .cameras
                    .iter()
                    .map(|c| c.remap(&w.observations))
                    .collect(),
                phases: ep
                    .phases
                    .as_ref()
                    .map(|p| w.observations.iter().map(|&o| p[o]).collect()),
                source: ep.source.clone(),
                provenance: Some(Provenance {
                    episode: ep.index,
                    observation: w.observations,
                    action: w.actions,
                }),
            });
        }
    }
    let summary = ExportSummary {
        source_episodes: ds.episodes.len(),
        source_frames: ds.total_frames(),
        episodes: episodes.len(),
        frames: episodes.iter().map(Episode::len).sum(),
    };
    Ok((
        Dataset {
            episodes,
            ..ds.clone()
        },
        summary,
    ))
}
