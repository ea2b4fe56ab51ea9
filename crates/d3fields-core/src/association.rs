//! Instance association across views: per-view segmenters number instances
//! independently; this gives them consensus ids (the reference
//! implementation's mask alignment).
//!
//! # Algorithm
//! 1. Every pixel with a depth reading and a non-zero local label is
//!    back-projected, `x = Tᵢ⁻¹ (z·K⁻¹ [u, v, 1]ᵀ)`, and voxelised at
//!    [`AssociationParams::voxel_m`]: instance `l` of view `i` becomes the
//!    voxel set `S_{i,l}`.
//! 2. Two instances of *different* views with the same class are merged
//!    (union–find) when their voxel IoU `|S ∩ S'| / |S ∪ S'|` exceeds
//!    [`AssociationParams::iou_threshold`]. Each merged group is one
//!    consensus instance; ids `1..=K` are given in order of each group's first
//!    member (view, then local id); background is 0.
//! 3. A voxel claimed by several consensus instances goes to the one seen by
//!    the most views (ties: the lower id).
//! 4. Every view's mask is relabelled: a labelled pixel with a depth reading
//!    takes the owner of its voxel; one without takes its group's id;
//!    background stays 0.

use std::collections::HashMap;

use crate::camera::Camera;
use crate::error::{Error, Result};

/// Parameters of [`associate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationParams {
    /// Voxel edge, metres. Default 0.03.
    pub voxel_m: f64,
    /// Minimum voxel IoU to merge two instances. Default 0.2.
    pub iou_threshold: f64,
}

impl Default for AssociationParams {
    fn default() -> Self {
        Self { voxel_m: 0.03, iou_threshold: 0.2 }
    }
}

/// One view's input: its camera, depth and independently numbered
/// segmentation.
#[derive(Debug, Clone, Copy)]
pub struct ViewSegmentation<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// `H × W` z-depth, metres (0 or non-finite = no reading).
    pub depth_m: &'a [f32],
    /// `H × W` local instance ids (0 = background).
    pub labels: &'a [u16],
    /// Semantic class of each local id (`classes[l]`); empty = all one class.
    pub classes: &'a [u32],
}

/// The consensus labelling.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Association {
    /// Per view, the relabelled `H × W` mask (consensus ids, 0 = background).
    pub labels: Vec<Vec<u16>>,
    /// Per view, local id → consensus id of its group (0 for background and
    /// for ids that do not occur).
    pub local_to_consensus: Vec<Vec<u16>>,
    /// Number of consensus ids, background included (`K + 1`).
    pub num_instances: usize,
    /// Class of each consensus id (index 0, background, is 0).
    pub classes: Vec<u32>,
    /// Number of views in which each consensus instance appears (index 0 is 0).
    pub views_per_instance: Vec<usize>,
}

/// Packs a voxel index into a key (21 bits per axis, offset by 2^20).
fn voxel_key(p: [f64; 3], voxel: f64) -> Option<u64> {
    let mut key = 0u64;
    for (a, &c) in p.iter().enumerate() {
        let i = (c / voxel).floor() + (1u64 << 20) as f64;
        if !(0.0..(1u64 << 21) as f64).contains(&i) {
            return None;
        }
        key |= (i as u64) << (21 * a);
    }
    Some(key)
}

/// Per pixel: the voxel key of its back-projection, if it has a reading.
fn pixel_voxels(seg: &ViewSegmentation<'_>, voxel: f64) -> Vec<Option<u64>> {
    let k = seg.camera.intrinsics();
    let to_world = seg.camera.pixel_to_world();
    seg.depth_m
        .iter()
        .enumerate()
        .map(|(idx, &z)| {
            if !(z.is_finite() && z > 0.0) {
                return None;
            }
            let (u, v, z) = ((idx % k.width) as f64, (idx / k.width) as f64, z as f64);
            let xw = to_world(u, v, z);
            voxel_key([xw.x, xw.y, xw.z], voxel)
        })
        .collect()
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

fn intersection(a: &[u64], b: &[u64]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

/// Associates the instances of `views` (see the module documentation).
///
/// ```
/// use d3fields_core::association::{associate, AssociationParams, ViewSegmentation};
/// use d3fields_core::{Camera, Intrinsics};
/// use nalgebra::Matrix4;
/// // One 2×1 view: a labelled pixel and a background pixel.
/// let cam = Camera::new(Intrinsics::new(1.0, 1.0, 0.5, 0.0, 2, 1).unwrap(), Matrix4::identity()).unwrap();
/// let seg = ViewSegmentation { camera: &cam, depth_m: &[1.0, 1.0], labels: &[7, 0], classes: &[] };
/// let a = associate(&[seg], &AssociationParams::default()).unwrap();
/// assert_eq!(a.labels[0], vec![1, 0]);
/// assert_eq!(a.num_instances, 2);
/// ```
pub fn associate(views: &[ViewSegmentation<'_>], params: &AssociationParams) -> Result<Association> {
    if !(params.voxel_m.is_finite() && params.voxel_m > 0.0) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "voxel_m",
            reason: format!("must be positive and finite, got {}", params.voxel_m),
        });
    }
    if !(params.iou_threshold.is_finite() && (0.0..=1.0).contains(&params.iou_threshold)) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "iou_threshold",
            reason: format!("an IoU must be in [0, 1], got {}", params.iou_threshold),
        });
    }
    for (i, v) in views.iter().enumerate() {
        let k = v.camera.intrinsics();
        let n = k.width * k.height;
        for (argument, len) in [("depth_m", v.depth_m.len()), ("labels", v.labels.len())] {
            if len != n {
                return Err(Error::Shape {
                    location: format!("view {i}: "),
                    argument,
                    expected: format!("[{}, {}]", k.height, k.width),
                    actual: format!("{len} elements"),
                });
            }
        }
        if let Some(&l) = v.labels.iter().find(|&&l| !v.classes.is_empty() && l as usize >= v.classes.len()) {
            return Err(Error::InvalidValue {
                location: format!("view {i}: "),
                argument: "classes",
                reason: format!("no class for local id {l} ({} classes)", v.classes.len()),
            });
        }
    }
    // 1. Voxel sets per (view, local id).
    let voxels: Vec<Vec<Option<u64>>> = views.iter().map(|v| pixel_voxels(v, params.voxel_m)).collect();
    let mut nodes: Vec<(usize, u16)> = Vec::new();
    let mut sets: Vec<Vec<u64>> = Vec::new();
    let mut node_of: HashMap<(usize, u16), usize> = HashMap::new();
    for (i, v) in views.iter().enumerate() {
        let mut by_label: HashMap<u16, Vec<u64>> = HashMap::new();
        for (p, &l) in v.labels.iter().enumerate() {
            if l != 0 {
                let entry = by_label.entry(l).or_default();
                if let Some(key) = voxels[i][p] {
                    entry.push(key);
                }
            }
        }
        let mut labels: Vec<u16> = by_label.keys().copied().collect();
        labels.sort_unstable();
        for l in labels {
            let mut s = by_label.remove(&l).unwrap_or_default();
            s.sort_unstable();
            s.dedup();
            node_of.insert((i, l), nodes.len());
            nodes.push((i, l));
            sets.push(s);
        }
    }
    let class = |(i, l): (usize, u16)| views[i].classes.get(l as usize).copied().unwrap_or(0);
    // 2. Merge across views by IoU.
    let mut parent: Vec<usize> = (0..nodes.len()).collect();
    for a in 0..nodes.len() {
        for b in a + 1..nodes.len() {
            if nodes[a].0 == nodes[b].0
                || class(nodes[a]) != class(nodes[b])
                || sets[a].is_empty()
                || sets[b].is_empty()
            {
                continue;
            }
            let inter = intersection(&sets[a], &sets[b]);
            let union = sets[a].len() + sets[b].len() - inter;
            if inter as f64 / union as f64 > params.iou_threshold {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    // Consensus ids in order of first member (nodes are sorted by view, then id).
    let mut id_of_root: HashMap<usize, u16> = HashMap::new();
    let mut node_id = vec![0u16; nodes.len()];
    let mut classes = vec![0u32];
    for n in 0..nodes.len() {
        let r = find(&mut parent, n);
        let next = id_of_root.len() + 1;
        if next > u16::MAX as usize {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "labels",
                reason: "more than 65535 consensus instances".into(),
            });
        }
        let id = *id_of_root.entry(r).or_insert_with(|| {
            classes.push(class(nodes[n]));
            next as u16
        });
        node_id[n] = id;
    }
    let num_instances = id_of_root.len() + 1;
    let mut view_sets = vec![std::collections::BTreeSet::new(); num_instances];
    for (n, &(i, _)) in nodes.iter().enumerate() {
        view_sets[node_id[n] as usize].insert(i);
    }
    let views_per_instance: Vec<usize> = view_sets.iter().map(|s| s.len()).collect();
    // 3. Voxel owners: the claiming instance seen by the most views.
    let mut owner: HashMap<u64, u16> = HashMap::new();
    for (n, s) in sets.iter().enumerate() {
        let id = node_id[n];
        for &key in s {
            owner
                .entry(key)
                .and_modify(|o| {
                    let (vo, vn) = (views_per_instance[*o as usize], views_per_instance[id as usize]);
                    if vn > vo || (vn == vo && id < *o) {
                        *o = id;
                    }
                })
                .or_insert(id);
        }
    }
    // 4. Relabel.
    let mut local_to_consensus = Vec::with_capacity(views.len());
    let mut labels = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        let max_local = v.labels.iter().copied().max().unwrap_or(0) as usize;
        let mut map = vec![0u16; max_local + 1];
        for (l, m) in map.iter_mut().enumerate().skip(1) {
            if let Some(&n) = node_of.get(&(i, l as u16)) {
                *m = node_id[n];
            }
        }
        let out = v
            .labels
            .iter()
            .zip(&voxels[i])
            .map(
                |(&l, key)| {
                    if l == 0 { 0 } else { key.and_then(|k| owner.get(&k).copied()).unwrap_or(map[l as usize]) }
                },
            )
            .collect();
        local_to_consensus.push(map);
        labels.push(out);
    }
    Ok(Association { labels, local_to_consensus, num_instances, classes, views_per_instance })
}
