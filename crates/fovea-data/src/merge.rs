//! Joining datasets: the parts of a sharded collection (`fovea collect scripted --shard K/N`,
//! one per job-array element) into one dataset, as `fovea dataset merge OUT DS...` does.

use crate::format::DatasetError;
use crate::lerobot::DatasetWriter;
use crate::reader::Dataset;
use std::path::{Path, PathBuf};

/// What a merge wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct MergeSummary {
    /// Episodes in the merged dataset.
    pub episodes: usize,
    /// Frames in the merged dataset.
    pub frames: u64,
}

/// Joins the datasets `parts` (recorded with one spec: task, cameras, size, format, scene,
/// noise) into a new dataset at `out`. Episodes are ordered by their simulation seed when every
/// episode records one (so shards interleave back into the order one collection would have
/// written), else part by part; indices are renumbered and the statistics aggregated exactly
/// from the episodes' own. Refused: an existing `out`, parts of different specs, a seed
/// recorded twice. `out` is written as collection writes, episode by episode with a commit
/// each, so an interrupted merge leaves a valid dataset of the episodes joined so far.
pub fn merge_datasets(out: &Path, parts: &[PathBuf]) -> Result<MergeSummary, DatasetError> {
    let mismatch =
        |root: &Path, message: String| DatasetError::Mismatch { root: root.to_path_buf(), message };
    if parts.is_empty() {
        return Err(mismatch(out, "name the datasets to merge".into()));
    }
    if out.exists() && std::fs::read_dir(out).map_or(true, |mut d| d.next().is_some()) {
        return Err(mismatch(out, "the output exists: merge into a new folder".into()));
    }
    let datasets: Vec<Dataset> = parts.iter().map(|p| Dataset::open(p)).collect::<Result<_, _>>()?;
    let spec = datasets[0].spec();
    if let Some(other) = datasets.iter().find(|d| d.spec() != spec) {
        return Err(mismatch(
            &other.root,
            format!(
                "it holds {:?}, {} holds {spec:?}: only datasets of one recording setup merge",
                other.spec(),
                parts[0].display()
            ),
        ));
    }
    // (dataset, episode position) in merged order.
    let mut order: Vec<(usize, usize)> =
        datasets.iter().enumerate().flat_map(|(d, ds)| (0..ds.episodes.len()).map(move |e| (d, e))).collect();
    let seed = |&(d, e): &(usize, usize)| datasets[d].episodes[e].seed;
    if order.iter().all(|x| seed(x).is_some()) {
        order.sort_by_key(|x| seed(x));
        if let Some(w) = order.windows(2).find(|w| seed(&w[0]) == seed(&w[1])) {
            return Err(mismatch(
                &datasets[w[1].0].root,
                format!(
                    "seed {} is recorded in {} and in {}: the parts must hold disjoint seeds",
                    seed(&w[0]).unwrap_or_default(),
                    datasets[w[0].0].root.display(),
                    datasets[w[1].0].root.display()
                ),
            ));
        }
    }
    let mut writer = DatasetWriter::open_or_create(out, spec)?;
    for (d, e) in order {
        writer.append_episode_from(&datasets[d], &datasets[d].episodes[e])?;
    }
    Ok(MergeSummary { episodes: writer.episodes().len(), frames: writer.total_frames() })
}
