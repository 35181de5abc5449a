//! HDBSCAN (Campello, Moulavi & Sander 2013; McInnes & Healy 2017) with an exact minimum
//! spanning tree, following the reference Python `hdbscan` package 0.8.x step by step:
//!
//! 1. core distance of a point = distance to its `min_samples`-th nearest *other* point
//!    (the Python code partitions the distance column, which holds the point itself at rank 0;
//!    its docstring says the point counts itself — the code is what we follow);
//! 2. mutual reachability `max(core(a), core(b), d(a, b))`;
//! 3. minimum spanning tree by Prim's algorithm on the dense matrix (exact; O(n²), which is fast
//!    for episode lengths of a few thousand frames);
//! 4. single-linkage tree from the MST edges sorted by weight (stable: Prim order breaks ties);
//! 5. condensed tree with `min_cluster_size`, visited breadth-first as Python does, so cluster
//!    ids are numbered the same way;
//! 6. excess-of-mass selection without the root (no single cluster), Python's tie rule (a
//!    parent is kept when its children are not *strictly* more stable);
//! 7. labels: a point belongs to the selected cluster above it in the condensed tree, else noise
//!    (−1); clusters numbered by ascending condensed id.
//!
//! Python's own algorithms disagree with each other where mutual-reachability weights tie
//! (`shared/reference/clustering.md`), so exact label equality is expected only without ties.

use serde::{Deserialize, Serialize};

use crate::error::CoreError;

/// HDBSCAN settings; defaults match `hdbscan.HDBSCAN(min_cluster_size=5)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct HdbscanConfig {
    /// Smallest group of points that counts as a cluster.
    pub min_cluster_size: usize,
    /// Neighbour rank of the core distance, excluding the point itself (Python's convention).
    pub min_samples: usize,
}

impl Default for HdbscanConfig {
    fn default() -> Self {
        Self {
            min_cluster_size: 5,
            min_samples: 5,
        }
    }
}

/// Label of a noise point.
pub const NOISE: i32 = -1;

/// Clusters `points` (row-major, `dim` coordinates each) with euclidean distance.
/// Returns one label per point: cluster ids 0.. or [`NOISE`].
pub fn hdbscan(points: &[f64], dim: usize, config: &HdbscanConfig) -> Result<Vec<i32>, CoreError> {
    if config.min_cluster_size < 2 || config.min_samples < 1 {
        return Err(CoreError::Config(format!(
            "hdbscan needs min_cluster_size ≥ 2 and min_samples ≥ 1, found {} and {}",
            config.min_cluster_size, config.min_samples
        )));
    }
    if dim == 0 || !points.len().is_multiple_of(dim) {
        return Err(CoreError::Shape(format!(
            "{} values are not rows of {dim} coordinates",
            points.len()
        )));
    }
    if points.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite(
            "hdbscan input contains NaN or infinity".into(),
        ));
    }
    let n = points.len() / dim;
    if n < 2 {
        return Ok(vec![NOISE; n]);
    }
    let dist = |a: usize, b: usize| -> f64 {
        let (pa, pb) = (
            &points[a * dim..(a + 1) * dim],
            &points[b * dim..(b + 1) * dim],
        );
        pa.iter()
            .zip(pb)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    let core = core_distances(n, config.min_samples, &dist);
    let mst = prim_mst(n, |a, b| dist(a, b).max(core[a]).max(core[b]));
    let linkage = single_linkage(n, mst);
    let condensed = condense(&linkage, n, config.min_cluster_size);
    let selected = select_eom(&condensed, n);
    Ok(assign_labels(&condensed, n, &selected))
}

fn core_distances(n: usize, min_samples: usize, dist: &impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let k = min_samples.min(n - 1);
    let mut row = vec![0.0; n];
    (0..n)
        .map(|i| {
            for (j, r) in row.iter_mut().enumerate() {
                *r = dist(i, j);
            }
            *row.select_nth_unstable_by(k, f64::total_cmp).1
        })
        .collect()
}

/// Exact MST edges (a, b, weight) in the order Prim's algorithm adds them, starting at point 0.
fn prim_mst(n: usize, weight: impl Fn(usize, usize) -> f64) -> Vec<(usize, usize, f64)> {
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut from = vec![0usize; n];
    let mut edges = Vec::with_capacity(n - 1);
    let mut current = 0;
    in_tree[0] = true;
    for _ in 1..n {
        let mut next = usize::MAX;
        let mut next_w = f64::INFINITY;
        for j in 0..n {
            if in_tree[j] {
                continue;
            }
            let w = weight(current, j);
            if w < best[j] {
                best[j] = w;
                from[j] = current;
            }
            if best[j] < next_w || next == usize::MAX {
                next_w = best[j];
                next = j;
            }
        }
        in_tree[next] = true;
        edges.push((from[next], next, next_w));
        current = next;
    }
    edges
}

/// A merge of the single-linkage tree: node ids < n are points, n + i is the i-th merge.
#[derive(Debug, Clone, Copy)]
struct Merge {
    left: usize,
    right: usize,
    distance: f64,
    size: usize,
}

fn single_linkage(n: usize, mut edges: Vec<(usize, usize, f64)>) -> Vec<Merge> {
    edges.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut parent: Vec<usize> = (0..2 * n - 1).collect();
    let mut size = vec![1usize; 2 * n - 1];
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        let mut root = x;
        while parent[root] != root {
            root = parent[root];
        }
        while parent[x] != root {
            let next = parent[x];
            parent[x] = root;
            x = next;
        }
        root
    }
    edges
        .iter()
        .enumerate()
        .map(|(i, &(a, b, w))| {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            let node = n + i;
            size[node] = size[ra] + size[rb];
            parent[ra] = node;
            parent[rb] = node;
            Merge {
                left: ra,
                right: rb,
                distance: w,
                size: size[node],
            }
        })
        .collect()
}

/// A row of the condensed tree: `child` (a point < n or a cluster ≥ n) leaves `parent` at `lambda`.
#[derive(Debug, Clone, Copy)]
struct Condensed {
    parent: usize,
    child: usize,
    lambda: f64,
    child_size: usize,
}

fn condense(linkage: &[Merge], n: usize, min_cluster_size: usize) -> Vec<Condensed> {
    let root = 2 * n - 2;
    let count = |node: usize| if node < n { 1 } else { linkage[node - n].size };
    let children = |node: usize| {
        let m = linkage[node - n];
        (m.left, m.right)
    };
    // Breadth-first order of the whole hierarchy, level by level, (left, right) per node.
    let bfs = |start: usize| -> Vec<usize> {
        let mut out = Vec::new();
        let mut level = vec![start];
        while !level.is_empty() {
            out.extend_from_slice(&level);
            level = level
                .iter()
                .filter(|&&x| x >= n)
                .flat_map(|&x| {
                    let (l, r) = children(x);
                    [l, r]
                })
                .collect();
        }
        out
    };
    let mut relabel = vec![0usize; root + 1];
    relabel[root] = n;
    let mut next_label = n + 1;
    let mut ignore = vec![false; root + 1];
    let mut out = Vec::new();
    for node in bfs(root) {
        if ignore[node] || node < n {
            continue;
        }
        let (left, right) = children(node);
        let d = linkage[node - n].distance;
        let lambda = if d > 0.0 { 1.0 / d } else { f64::INFINITY };
        let (lc, rc) = (count(left), count(right));
        let parent = relabel[node];
        let fall_out = |sub: usize, out: &mut Vec<Condensed>, ignore: &mut Vec<bool>| {
            for s in bfs(sub) {
                if s < n {
                    out.push(Condensed {
                        parent,
                        child: s,
                        lambda,
                        child_size: 1,
                    });
                }
                ignore[s] = true;
            }
        };
        match (lc >= min_cluster_size, rc >= min_cluster_size) {
            (true, true) => {
                for (c, size) in [(left, lc), (right, rc)] {
                    relabel[c] = next_label;
                    next_label += 1;
                    out.push(Condensed {
                        parent,
                        child: relabel[c],
                        lambda,
                        child_size: size,
                    });
                }
            }
            (false, false) => {
                fall_out(left, &mut out, &mut ignore);
                fall_out(right, &mut out, &mut ignore);
            }
            (false, true) => {
                relabel[right] = parent;
                fall_out(left, &mut out, &mut ignore);
            }
            (true, false) => {
                relabel[left] = parent;
                fall_out(right, &mut out, &mut ignore);
            }
        }
    }
    out
}

/// Excess-of-mass selection; returns the selected cluster ids (condensed ids ≥ n + 1).
fn select_eom(tree: &[Condensed], n: usize) -> Vec<usize> {
    let Some(max_id) = tree.iter().map(|r| r.parent.max(r.child)).max() else {
        return Vec::new();
    };
    let mut birth = vec![0.0f64; max_id + 1];
    for r in tree.iter().filter(|r| r.child >= n) {
        birth[r.child] = r.lambda;
    }
    let mut stability = vec![0.0f64; max_id + 1];
    for r in tree {
        stability[r.parent] += (r.lambda - birth[r.parent]) * r.child_size as f64;
    }
    let mut cluster_children: Vec<Vec<usize>> = vec![Vec::new(); max_id + 1];
    for r in tree.iter().filter(|r| r.child >= n) {
        cluster_children[r.parent].push(r.child);
    }
    let root = n;
    let mut is_cluster = vec![false; max_id + 1];
    // Descending ids visit children before parents (children always get larger ids).
    // Every id in root+1..=max_id is a cluster: condense() hands them out consecutively.
    for node in (root + 1..=max_id).rev() {
        is_cluster[node] = true;
        let subtree: f64 = cluster_children[node].iter().map(|&c| stability[c]).sum();
        if subtree > stability[node] {
            is_cluster[node] = false;
            stability[node] = subtree;
        } else {
            let mut stack = cluster_children[node].clone();
            while let Some(c) = stack.pop() {
                is_cluster[c] = false;
                stack.extend_from_slice(&cluster_children[c]);
            }
        }
    }
    (root + 1..=max_id).filter(|&c| is_cluster[c]).collect()
}

fn assign_labels(tree: &[Condensed], n: usize, selected: &[usize]) -> Vec<i32> {
    let max_id = tree
        .iter()
        .map(|r| r.parent.max(r.child))
        .max()
        .unwrap_or(n);
    let mut parent_of = vec![usize::MAX; max_id + 1];
    for r in tree {
        parent_of[r.child] = r.parent;
    }
    let mut label_of = vec![NOISE; max_id + 1];
    for (i, &c) in selected.iter().enumerate() {
        label_of[c] = i as i32;
    }
    (0..n)
        .map(|p| {
            let mut node = parent_of[p];
            while node != usize::MAX {
                if label_of[node] != NOISE {
                    return label_of[node];
                }
                node = parent_of[node];
            }
            NOISE
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs() -> Vec<f64> {
        // Three tight 2-D groups of 10, far apart, plus two isolated points.
        let mut pts = Vec::new();
        for (cx, cy) in [(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)] {
            for i in 0..10 {
                let a = i as f64 * 0.63;
                pts.extend_from_slice(&[
                    cx + 0.3 * a.cos() * (1.0 + 0.1 * i as f64),
                    cy + 0.3 * a.sin(),
                ]);
            }
        }
        pts.extend_from_slice(&[20.0, 20.0, -15.0, -15.0]);
        pts
    }

    #[test]
    fn separates_blobs_and_marks_noise() {
        let labels = hdbscan(&blobs(), 2, &HdbscanConfig::default()).unwrap();
        for g in 0..3 {
            let first = labels[g * 10];
            assert!(first >= 0);
            assert!(
                labels[g * 10..g * 10 + 10].iter().all(|&l| l == first),
                "{labels:?}"
            );
        }
        assert_ne!(labels[0], labels[10]);
        assert_ne!(labels[10], labels[20]);
        assert_eq!(&labels[30..], &[NOISE, NOISE]);
    }

    #[test]
    fn core_distance_excludes_the_point_itself() {
        // On a line 0,1,2,...: the 2nd nearest other point of 0 is at distance 2.
        let dist = |a: usize, b: usize| (a as f64 - b as f64).abs();
        let core = core_distances(6, 2, &dist);
        assert_eq!(core, vec![2.0, 1.0, 1.0, 1.0, 1.0, 2.0]);
    }

    #[test]
    fn mst_is_minimal() {
        let pts = blobs();
        let n = pts.len() / 2;
        let d = |a: usize, b: usize| {
            ((pts[2 * a] - pts[2 * b]).powi(2) + (pts[2 * a + 1] - pts[2 * b + 1]).powi(2)).sqrt()
        };
        let edges = prim_mst(n, d);
        assert_eq!(edges.len(), n - 1);
        // Every non-tree edge is at least as heavy as the heaviest edge on its tree path: check
        // the cheaper cut property on a few cuts instead — each edge is the lightest crossing
        // the cut Prim made when it was added.
        let mut in_tree = vec![false; n];
        in_tree[0] = true;
        for &(a, b, w) in &edges {
            assert!(in_tree[a] && !in_tree[b]);
            for i in (0..n).filter(|&i| in_tree[i]) {
                for j in (0..n).filter(|&j| !in_tree[j]) {
                    assert!(d(i, j) >= w - 1e-12);
                }
            }
            in_tree[b] = true;
        }
    }

    #[test]
    fn too_few_points_is_all_noise() {
        assert_eq!(
            hdbscan(
                &[0.0, 0.0, 1.0, 1.0, 2.0, 2.0],
                2,
                &HdbscanConfig::default()
            )
            .unwrap(),
            vec![NOISE; 3]
        );
        assert!(hdbscan(&[0.0, f64::NAN], 2, &HdbscanConfig::default()).is_err());
    }
}
