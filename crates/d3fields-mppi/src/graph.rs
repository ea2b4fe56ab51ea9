//! The particle graph the dynamics network runs on: nodes (object keypoints and
//! pusher points), edges built each step from the cells of a spatial hash
//! (found by one vectorised distance pass in scenes of up to 512 nodes, by
//! walking the hash's buckets in larger ones: the same edges either way, see
//! [`GraphBuilder::build`]), and the node and edge input features.
//!
//! **Nodes.** Each scene contributes its object keypoints, then
//! `pusher.points` pusher nodes on the pusher's outline in the `xy` plane
//! ([`PusherShape::node_offsets`]): a circle of radius `pusher.radius`
//! around the pusher centre, or for a paddle (`pusher.half_width > 0`) the
//! stadium of that radius around a segment of half-length `half_width`
//! held across the pusher's displacement. Node input (`NODE_INPUTS = 5`):
//! `[is_object, is_pusher, Δx/s, Δy/s, Δz/s]`, the displacement this step
//! (zero for objects, the pusher's prescribed motion for pusher nodes) divided
//! by the displacement scale `s`. With [`GraphParams::instance_roots`], each
//! instance of the scene also gets one *root* node at its keypoints' centroid
//! (after the pusher nodes), with input all zeros (neither object nor pusher).
//!
//! **Edges** `sender → receiver`: every object node receives from the (at most
//! `max_neighbors`) nearest other object nodes within `radius` — of the same or
//! of other instances — and from pusher nodes within `radius`: with
//! `max_pusher_neighbors = k > 0` the `k` nearest pusher nodes on top of the
//! object neighbours, with `0` pusher and object nodes compete for the same
//! `max_neighbors` slots (the first model's rule). With roots, every keypoint
//! also receives from its instance's root and the root from every keypoint of
//! its instance (whatever the distance), so one round carries the push to the
//! whole instance: without them, information travels only about one
//! neighbour spacing per propagation round and a rigid object's far side
//! cannot know it is pushed. Pusher nodes receive nothing. Edge input
//! (`EDGE_INPUTS = 8`): `[(x_r − x_s)/radius (3), same_instance, receiver
//! is_object, receiver is_pusher, sender is_object, sender is_pusher]` (a root
//! has both of its type flags zero). Edges are stored sorted by receiver
//! (`recv_start` indexes them).
//!
//! **Frame.** With [`GraphParams::frame`] = [`GraphFrame::Push`] the planar
//! parts of the relative positions and of the pusher's displacement input
//! are turned into the frame of each step's push, and a rod's pusher nodes
//! turn with it ([`crate::frame`]).

use crate::error::{Error, Result, check_len};
use crate::frame::{GraphFrame, IDENTITY, turn, turn_back};
use crate::kernels::within_radius;
use d3fields_core::SimdLevel;

/// The number of node input features.
pub const NODE_INPUTS: usize = 5;
/// The number of edge input features.
pub const EDGE_INPUTS: usize = 8;
/// The instance id given to pusher nodes.
pub const PUSHER_INSTANCE: u32 = u32::MAX;

/// The pusher's shape in the graph.
#[derive(Clone, Debug, PartialEq)]
pub struct PusherShape {
    /// Radius of the circle the pusher nodes lie on (m); for a paddle, its
    /// half thickness.
    pub radius: f32,
    /// Number of pusher nodes on the outline.
    pub points: usize,
    /// Half-length of the segment, across the direction of motion, that the
    /// outline surrounds (m): 0 for a round rod, `w/2 − radius` for a
    /// paddle `w` wide.
    pub half_width: f32,
}

impl Default for PusherShape {
    fn default() -> Self {
        Self { radius: 0.01, points: 8, half_width: 0.0 }
    }
}

impl PusherShape {
    /// A round rod of `radius` with `points` nodes on its circle.
    ///
    /// ```
    /// let rod = d3fields_mppi::PusherShape::rod(0.01, 8);
    /// assert_eq!(rod.half_width, 0.0);
    /// ```
    pub fn rod(radius: f32, points: usize) -> Self {
        Self { radius, points, half_width: 0.0 }
    }

    /// A flat paddle `width` wide and `2 · radius` thick, held across its
    /// motion, with `points` nodes on its outline.
    ///
    /// ```
    /// let paddle = d3fields_mppi::PusherShape::paddle(0.01, 0.12, 16);
    /// assert!((paddle.half_width - 0.05).abs() < 1e-7);
    /// ```
    pub fn paddle(radius: f32, width: f32, points: usize) -> Self {
        Self { radius, points, half_width: Self::paddle_half_width(radius, width) }
    }

    /// Half the length of the centre line of a paddle `width` wide and
    /// `2 · radius` thick: `max(width/2 − radius, 0)` (0 for a round rod,
    /// `width = 0`). The planner's clearance uses the same value.
    ///
    /// ```
    /// use d3fields_mppi::PusherShape;
    /// assert_eq!(PusherShape::paddle_half_width(0.01, 0.12), PusherShape::paddle(0.01, 0.12, 16).half_width);
    /// assert_eq!(PusherShape::paddle_half_width(0.01, 0.0), 0.0);
    /// ```
    pub fn paddle_half_width(radius: f32, width: f32) -> f32 {
        (0.5 * width - radius).max(0.0)
    }

    /// How far the outline reaches from the pusher centre (m).
    pub fn reach(&self) -> f32 {
        self.radius + self.half_width
    }

    /// The node offsets from the pusher centre in the `xy` plane, for a
    /// pusher moving along `direction` (need not be unit; zero means `+x`).
    /// A rod: `r (cos 2πk/n, sin 2πk/n)`. A paddle: `n` points evenly spaced
    /// by arc length along the stadium `{ p : dist(p, segment) = r }`, the
    /// segment from `−h·a` to `h·a` with `a` the direction turned by +90°,
    /// starting at the front face's centre `r·d̂`.
    ///
    /// ```
    /// let offsets = d3fields_mppi::PusherShape::paddle(0.01, 0.12, 12).node_offsets([0.0, 1.0]);
    /// assert_eq!(offsets.len(), 12);
    /// assert!(offsets.iter().all(|o| o[0].abs() <= 0.06 + 1e-6 && o[1].abs() <= 0.01 + 1e-6));
    /// ```
    pub fn node_offsets(&self, direction: [f32; 2]) -> Vec<[f32; 2]> {
        (0..self.points).map(|k| self.node_offset(k, direction)).collect()
    }

    /// Offset `k` of [`Self::node_offsets`] (no allocation, for the graph
    /// builder's hot loop).
    pub fn node_offset(&self, k: usize, direction: [f32; 2]) -> [f32; 2] {
        let (n, r, h) = (self.points, self.radius, self.half_width);
        if h <= 0.0 {
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            return [r * a.cos(), r * a.sin()];
        }
        let norm = direction[0].hypot(direction[1]);
        let d = if norm > 1e-12 { [direction[0] / norm, direction[1] / norm] } else { [1.0, 0.0] };
        let across = [-d[1], d[0]];
        // The outline in the pusher's frame (u along d, v along `across`),
        // walked from (r, 0): front face to v = h, arc round the end, back
        // face to v = −h, arc, front face back to the start.
        let arc = std::f32::consts::PI * r;
        let perimeter = 4.0 * h + 2.0 * arc;
        let mut s = perimeter * k as f32 / n as f32;
        let (u, v) = if s < h {
            (r, s)
        } else if s < h + arc {
            s -= h;
            let a = s / r.max(1e-12);
            (r * a.cos(), h + r * a.sin())
        } else if s < 3.0 * h + arc {
            s -= h + arc;
            (-r, h - s)
        } else if s < 3.0 * h + 2.0 * arc {
            s -= 3.0 * h + arc;
            let a = s / r.max(1e-12);
            (-r * a.cos(), -h - r * a.sin())
        } else {
            (r, s - 4.0 * h - 2.0 * arc)
        };
        [u * d[0] + v * across[0], u * d[1] + v * across[1]]
    }
}

/// How edges and features are built.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphParams {
    /// Connection radius (m), default 5 cm.
    pub radius: f32,
    /// At most this many senders per receiver (the nearest), default 10.
    pub max_neighbors: usize,
    /// Displacement scale `s` (m) dividing node displacement inputs.
    pub displacement_scale: f32,
    /// The pusher's nodes.
    pub pusher: PusherShape,
    /// At most this many pusher senders per object receiver (nearest within
    /// `radius`), chosen separately from the object senders; 0 = pusher and
    /// object senders share the `max_neighbors` slots. Default 8.
    pub max_pusher_neighbors: usize,
    /// One root node per instance, connected both ways to all its keypoints
    /// (see the module docs). Default true.
    pub instance_roots: bool,
    /// The frame of the planar features ([`crate::frame`]). Default
    /// [`GraphFrame::World`].
    pub frame: GraphFrame,
}

impl Default for GraphParams {
    fn default() -> Self {
        Self {
            radius: 0.05,
            max_neighbors: 10,
            displacement_scale: 0.02,
            pusher: PusherShape::default(),
            max_pusher_neighbors: 8,
            instance_roots: true,
            frame: GraphFrame::World,
        }
    }
}

impl GraphParams {
    /// The first model's graph rules (no roots, pusher senders competing for
    /// `max_neighbors`), which files without these settings were trained with.
    pub fn legacy(radius: f32, max_neighbors: usize, displacement_scale: f32, pusher: PusherShape) -> Self {
        Self {
            radius,
            max_neighbors,
            displacement_scale,
            pusher,
            max_pusher_neighbors: 0,
            instance_roots: false,
            frame: GraphFrame::World,
        }
    }
}

impl GraphParams {
    /// Checks the values are in range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: &str| Err(Error::InvalidParameter { name, reason: reason.into() });
        if !(self.radius > 0.0) || !self.radius.is_finite() {
            return bad("radius", "must be positive");
        }
        if self.max_neighbors == 0 {
            return bad("max_neighbors", "must be at least 1");
        }
        if !(self.displacement_scale > 0.0) || !self.displacement_scale.is_finite() {
            return bad("displacement_scale", "must be positive");
        }
        if !(self.pusher.radius >= 0.0) || !self.pusher.radius.is_finite() {
            return bad("pusher.radius", "must be non-negative");
        }
        if !(self.pusher.half_width >= 0.0) || !self.pusher.half_width.is_finite() {
            return bad("pusher.half_width", "must be non-negative");
        }
        Ok(())
    }
}

/// One scene to put in a batch: object keypoints and the pusher this step.
#[derive(Clone, Copy, Debug)]
pub struct GraphInput<'a> {
    /// Object keypoint positions, row-major `N × 3`.
    pub objects: &'a [f32],
    /// The instance id of each keypoint (`N`).
    pub instance_ids: &'a [u32],
    /// The pusher centre at the start of the step.
    pub pusher: [f32; 3],
    /// The pusher's displacement during the step.
    pub pusher_displacement: [f32; 3],
}

/// A batch of scenes as one block-diagonal graph.
#[derive(Clone, Debug, Default)]
pub struct GraphBatch {
    /// Node positions, row-major `N × 3`.
    pub positions: Vec<f32>,
    /// Instance id per node ([`PUSHER_INSTANCE`] for pusher nodes).
    pub instance: Vec<u32>,
    /// Whether each node is an object keypoint.
    pub is_object: Vec<bool>,
    /// Node inputs, row-major `N × NODE_INPUTS`.
    pub node_features: Vec<f32>,
    /// Edge inputs, row-major `E × EDGE_INPUTS`.
    pub edge_features: Vec<f32>,
    /// Receiver node of each edge (sorted).
    pub receivers: Vec<u32>,
    /// Sender node of each edge.
    pub senders: Vec<u32>,
    /// Edges of receiver `i` are `recv_start[i]..recv_start[i + 1]` (`N + 1`).
    pub recv_start: Vec<u32>,
    /// First node of each scene (`scenes + 1` entries).
    pub scene_start: Vec<usize>,
    /// Number of object nodes of each scene (they come first in the scene).
    pub scene_objects: Vec<usize>,
    /// Root nodes (global index), one per instance and scene, when
    /// [`GraphParams::instance_roots`] is set.
    pub roots: Vec<u32>,
    /// The members of root `k` are `root_members[root_start[k]..root_start[k + 1]]`
    /// (`roots.len() + 1` entries once the batch is finished).
    pub root_start: Vec<u32>,
    /// Member keypoints (global indices) of the roots, root by root.
    pub root_members: Vec<u32>,
    /// The heading `(cos φ, sin φ)` of each scene's feature frame, with
    /// [`GraphFrame::Push`]; empty when every scene is in the world frame
    /// ([`crate::frame`]).
    pub scene_heading: Vec<[f32; 2]>,
}

impl GraphBatch {
    /// The number of nodes `N`.
    pub fn num_nodes(&self) -> usize {
        self.instance.len()
    }
    /// The number of edges `E`.
    pub fn num_edges(&self) -> usize {
        self.receivers.len()
    }
    /// The number of scenes.
    pub fn num_scenes(&self) -> usize {
        self.scene_objects.len()
    }
    /// The members (global node indices) of root `k`; the caller has checked
    /// the root arrays (`PropNet::forward` does) and `k < roots.len()`.
    pub(crate) fn root_members_of(&self, k: usize) -> &[u32] {
        &self.root_members[self.root_start[k] as usize..self.root_start[k + 1] as usize]
    }
}

/// The roots' arrays index within the batch: `root_start` has one entry
/// more than `roots` (or none, for a batch without roots), rises to
/// `root_members.len()`, and every root and member is a node.
pub(crate) fn check_roots(batch: &GraphBatch, n: usize) -> Result<()> {
    let bad = |reason: &str| Err(Error::InvalidParameter { name: "roots", reason: reason.into() });
    let starts = &batch.root_start;
    if batch.roots.is_empty() && batch.root_members.is_empty() && starts.len() <= 1 {
        return Ok(());
    }
    if starts.len() != batch.roots.len() + 1
        || starts.first() != Some(&0)
        || starts.last().map(|&v| v as usize) != Some(batch.root_members.len())
    {
        return bad("root_start must have roots.len() + 1 entries from 0 to root_members.len()");
    }
    if starts.windows(2).any(|w| w[0] > w[1]) {
        return bad("root_start must not decrease");
    }
    if batch.roots.iter().chain(&batch.root_members).any(|&i| i as usize >= n) {
        return bad("node index out of range");
    }
    Ok(())
}

/// Builds [`GraphBatch`]es, keeping its spatial-hash and distance buffers
/// between calls.
#[derive(Clone, Debug, Default)]
pub struct GraphBuilder {
    params: GraphParams,
    simd: Detected,
    search: Search,
    cell: Vec<[i32; 3]>,
    bucket: Vec<u32>,
    bucket_start: Vec<u32>,
    order: Vec<u32>,
    cursor: Vec<u32>,
    candidates: Vec<(f32, u32)>,
    pusher_candidates: Vec<(f32, u32)>,
    instances: Vec<(u32, usize, [f64; 3])>,
    root_of: Vec<u32>,
    pos: Vec<f32>,
    /// The scene's positions by coordinate, for the direct search.
    xyz: [Vec<f32>; 3],
    /// One receiver's squared distances to every node, for the direct search.
    d2: Vec<f32>,
    /// The nodes within the radius of one receiver (direct search).
    near: Vec<u32>,
    /// The direct search's candidates of one receiver as [`neighbour_key`]s:
    /// the object senders (all senders when pusher and object senders share
    /// the slots), then the pusher senders.
    keys: Vec<u64>,
    pusher_keys: Vec<u64>,
    select: Vec<u64>,
}

/// The SIMD level a builder runs its distance kernel at; detected by default.
#[derive(Clone, Copy, Debug)]
struct Detected(SimdLevel);

impl Default for Detected {
    fn default() -> Self {
        Self(SimdLevel::detect())
    }
}

/// How a builder finds each receiver's candidate senders (the same set, see
/// [`GraphBuilder::build_edges`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum Search {
    /// The direct search for scenes of at most [`DIRECT_SEARCH_MAX_NODES`]
    /// nodes, the spatial hash above.
    #[default]
    Auto,
    /// Always the spatial hash (the tests' reference).
    #[cfg(test)]
    Hash,
    /// Always the direct search.
    #[cfg(test)]
    Direct,
}

/// The most nodes (keypoints and pusher nodes) of a scene whose edges the
/// direct search builds; larger scenes go through the spatial hash, whose
/// work grows with the neighbourhoods instead of the scene.
const DIRECT_SEARCH_MAX_NODES: usize = 512;

/// The candidate `(d², j)` as one integer whose order is the spatial hash's
/// `(d², j)` order (`f32::total_cmp`, then `j`): for `d² ≥ +0`, as every
/// squared distance is, the float's bits order as the float does.
fn neighbour_key(d2: f32, j: usize) -> u64 {
    (u64::from(d2.to_bits()) << 32) | j as u64
}

/// The node index of a [`neighbour_key`].
fn key_node(key: u64) -> usize {
    (key & u64::from(u32::MAX)) as usize
}

/// Keeps, in their order, the `k` least of `keys` (distinct keys), using
/// `scratch`: with the keys in node order, the `k` nearest candidates (ties
/// by index) in node order, as [`keep_nearest`] and a sort by node give.
/// (Insertion into a sorted run of the least `k` so far was measured ~7%
/// slower per plan than `select_nth_unstable`: the keypoints' order is
/// spatial, so many keys are inserted.)
fn keep_least_in_order(keys: &mut Vec<u64>, k: usize, scratch: &mut Vec<u64>) {
    if k == 0 {
        keys.clear();
    } else if keys.len() > k {
        scratch.clear();
        scratch.extend_from_slice(keys);
        let (_, &mut kth, _) = scratch.select_nth_unstable(k - 1);
        keys.retain(|&key| key <= kth);
    }
}

/// Whether node `j` (cell `cj`, hash bucket `bj`) lies in one of the buckets
/// the spatial hash visits for a receiver in cell `ci`: the 27 cells around
/// `ci` (saturating at the `i32` range's ends). A neighbouring cell always
/// is; otherwise only a hash collision makes it one.
fn hash_visits(ci: [i32; 3], cj: [i32; 3], bj: u32, mask: u32) -> bool {
    if (0..3).all(|d| (i64::from(cj[d]) - i64::from(ci[d])).abs() <= 1) {
        return true;
    }
    (-1..=1).any(|dx| {
        (-1..=1).any(|dy| {
            (-1..=1).any(|dz| {
                let c = [ci[0].saturating_add(dx), ci[1].saturating_add(dy), ci[2].saturating_add(dz)];
                hash_cell(c, mask) == bj
            })
        })
    })
}

fn hash_cell(c: [i32; 3], mask: u32) -> u32 {
    let h = (c[0] as u32).wrapping_mul(73_856_093)
        ^ (c[1] as u32).wrapping_mul(19_349_663)
        ^ (c[2] as u32).wrapping_mul(83_492_791);
    h & mask
}

impl GraphBuilder {
    /// Makes a builder.
    ///
    /// ```
    /// use d3fields_mppi::{GraphBatch, GraphBuilder, GraphInput, GraphParams};
    /// let mut builder = GraphBuilder::new(GraphParams::default())?;
    /// let mut batch = GraphBatch::default();
    /// let objects = [0.0, 0.0, 0.0, 0.01, 0.0, 0.0];
    /// let scene = GraphInput { objects: &objects, instance_ids: &[0, 0], pusher: [0.5, 0.0, 0.0], pusher_displacement: [0.0; 3] };
    /// builder.build(&[scene], &mut batch)?;
    /// assert_eq!(batch.num_nodes(), 2 + 8 + 1); // keypoints, pusher ring, the instance's root
    /// // The two keypoints see each other and their root, the root sees both; the pusher is far.
    /// assert_eq!(batch.num_edges(), 2 + 2 + 2);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(params: GraphParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { params, ..Default::default() })
    }

    /// The builder with its distance kernel run at SIMD `level`, or the best
    /// level this CPU supports below it; every level builds the same graphs
    /// bit for bit (the kernel's arithmetic is the same scalar code).
    ///
    /// ```
    /// use d3fields_mppi::{GraphBuilder, GraphParams, SimdLevel};
    /// let builder = GraphBuilder::new(GraphParams::default())?.with_simd(SimdLevel::Scalar);
    /// assert_eq!(builder.simd(), SimdLevel::Scalar);
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.simd = Detected(SimdLevel::at_most(level));
        self
    }

    /// The SIMD level of the distance kernel.
    pub fn simd(&self) -> SimdLevel {
        self.simd.0
    }

    /// The parameters.
    pub fn params(&self) -> &GraphParams {
        &self.params
    }

    /// Clears `batch` and fills it with `scenes` (reusing its memory).
    ///
    /// An object receiver's candidate senders are the other nodes with
    /// `d² < radius²` whose hash bucket is one of the 27 cells' (side
    /// `radius`) around its own; the nearest are kept by `(d², index)`. Scenes
    /// of up to 512 nodes find them by `d²` to every node in one vectorised
    /// pass, then the bucket test; larger ones by walking the buckets. Both
    /// give the same set, so the same edges, bit for bit.
    pub fn build(&mut self, scenes: &[GraphInput<'_>], batch: &mut GraphBatch) -> Result<()> {
        Self::clear(batch);
        for s in scenes {
            self.push_scene(s, batch)?;
        }
        Self::finish(batch);
        Ok(())
    }

    /// Empties `batch`, keeping its memory (then [`GraphBuilder::push_scene`]
    /// each scene and [`GraphBuilder::finish`]).
    pub fn clear(batch: &mut GraphBatch) {
        batch.positions.clear();
        batch.instance.clear();
        batch.is_object.clear();
        batch.node_features.clear();
        batch.edge_features.clear();
        batch.receivers.clear();
        batch.senders.clear();
        batch.recv_start.clear();
        batch.scene_start.clear();
        batch.scene_objects.clear();
        batch.roots.clear();
        batch.root_start.clear();
        batch.root_members.clear();
        batch.scene_heading.clear();
    }

    /// Closes a batch filled by [`GraphBuilder::push_scene`].
    pub fn finish(batch: &mut GraphBatch) {
        batch.scene_start.push(batch.instance.len());
        batch.recv_start.push(batch.receivers.len() as u32);
        batch.root_start.push(batch.root_members.len() as u32);
    }

    /// Appends one scene (its nodes, edges and features) to `batch`.
    pub fn push_scene(&mut self, s: &GraphInput<'_>, batch: &mut GraphBatch) -> Result<()> {
        check_len("objects", s.objects.len(), s.instance_ids.len() * 3)?;
        if s.objects.iter().chain(&s.pusher).chain(&s.pusher_displacement).any(|x| !x.is_finite()) {
            return Err(Error::InvalidParameter { name: "scene", reason: "positions must be finite".into() });
        }
        if s.instance_ids.contains(&PUSHER_INSTANCE) {
            return Err(Error::InvalidParameter { name: "instance_ids", reason: "u32::MAX is reserved".into() });
        }
        let inv_s = 1.0 / self.params.displacement_scale;
        let first = batch.instance.len();
        batch.scene_start.push(first);
        let n_obj = s.instance_ids.len();
        batch.scene_objects.push(n_obj);
        batch.positions.extend_from_slice(s.objects);
        batch.instance.extend_from_slice(s.instance_ids);
        batch.is_object.extend(std::iter::repeat_n(true, n_obj));
        for _ in 0..n_obj {
            batch.node_features.extend_from_slice(&[1.0, 0.0, 0.0, 0.0, 0.0]);
        }
        let d = s.pusher_displacement;
        let np = self.params.pusher.points;
        let cs = self.params.frame.heading(d);
        if self.params.frame == GraphFrame::Push {
            batch.scene_heading.push(cs);
        }
        // The displacement input in the scene's frame: (|d_xy|, 0, d_z) with a push frame.
        let d_in = if cs == IDENTITY { [d[0], d[1]] } else { turn_back([d[0], d[1]], cs) };
        for k in 0..np {
            let offset = match self.params.frame {
                GraphFrame::World => self.params.pusher.node_offset(k, [d[0], d[1]]),
                GraphFrame::Push => turn(self.params.pusher.node_offset(k, [1.0, 0.0]), cs),
            };
            batch.positions.extend_from_slice(&[s.pusher[0] + offset[0], s.pusher[1] + offset[1], s.pusher[2]]);
            batch.instance.push(PUSHER_INSTANCE);
            batch.is_object.push(false);
            batch.node_features.extend_from_slice(&[0.0, 1.0, d_in[0] * inv_s, d_in[1] * inv_s, d[2] * inv_s]);
        }
        // Roots: one per instance, in order of first appearance, at the centroid.
        self.instances.clear();
        self.root_of.clear();
        if self.params.instance_roots {
            for (i, &id) in s.instance_ids.iter().enumerate() {
                let k = match self.instances.iter().position(|e| e.0 == id) {
                    Some(k) => k,
                    None => {
                        self.instances.push((id, 0, [0.0; 3]));
                        self.instances.len() - 1
                    }
                };
                let e = &mut self.instances[k];
                e.1 += 1;
                for d in 0..3 {
                    e.2[d] += f64::from(s.objects[3 * i + d]);
                }
                self.root_of.push(k as u32);
            }
            for &(id, count, sum) in &self.instances {
                let c = sum.map(|v| (v / count as f64) as f32);
                batch.positions.extend_from_slice(&c);
                batch.instance.push(id);
                batch.is_object.push(false);
                batch.node_features.extend_from_slice(&[0.0; NODE_INPUTS]);
            }
        }
        self.build_edges(first, n_obj + np, n_obj, cs, batch);
        Ok(())
    }

    /// Edges of the scene occupying nodes `first..first + n` (objects first).
    ///
    /// Each object receiver `i` takes its candidate senders from
    /// `{j ≠ i : bucket(j) ∈ H_i, d²(i, j) < radius²}`, `H_i` the hash
    /// buckets of the 27 cells of side `radius` around `i`'s cell, and keeps
    /// the nearest ones by `(d², j)` (module docs). Small scenes find that
    /// set directly: `d²` to every node in one vectorised pass, then the
    /// bucket test for the few within the radius (a neighbouring cell passes
    /// it at once). Larger ones ([`DIRECT_SEARCH_MAX_NODES`]) walk the
    /// buckets of `H_i`. Both give the same set, and the edges kept depend
    /// only on the set, so the graphs are the same bit for bit.
    fn build_edges(&mut self, first: usize, n: usize, n_obj: usize, cs: [f32; 2], batch: &mut GraphBatch) {
        let inv_r = 1.0 / self.params.radius;
        self.pos.clear();
        self.pos.extend_from_slice(&batch.positions[first * 3..(first + n) * 3]);
        let table = (2 * n).next_power_of_two().max(16);
        let mask = (table - 1) as u32;
        self.cell.clear();
        self.bucket.clear();
        for i in 0..n {
            let c = [0, 1, 2].map(|d| (self.pos[i * 3 + d] * inv_r).floor() as i32);
            self.cell.push(c);
            self.bucket.push(hash_cell(c, mask));
        }
        let direct = match self.search {
            Search::Auto => n <= DIRECT_SEARCH_MAX_NODES,
            #[cfg(test)]
            Search::Hash => false,
            #[cfg(test)]
            Search::Direct => true,
        };
        if direct {
            self.direct_edges(first, n, n_obj, mask, cs, batch);
        } else {
            self.hashed_edges(first, n, n_obj, table, cs, batch);
        }
        // Roots receive from every keypoint of their instance.
        for k in 0..self.instances.len() {
            let gr = first + n + k;
            batch.recv_start.push(batch.receivers.len() as u32);
            batch.roots.push(gr as u32);
            batch.root_start.push(batch.root_members.len() as u32);
            for i in (0..n_obj).filter(|&i| self.root_of[i] as usize == k) {
                push_edge(batch, gr, first + i, inv_r, cs);
                batch.root_members.push((first + i) as u32);
            }
        }
    }

    /// [`GraphBuilder::build_edges`]' direct search (cells and buckets in
    /// `self.cell`, `self.bucket`, hash table mask `mask`): the candidates in
    /// node order as [`neighbour_key`]s, the nearest kept by
    /// [`keep_least_in_order`], so the edges come out in node order.
    fn direct_edges(&mut self, first: usize, n: usize, n_obj: usize, mask: u32, cs: [f32; 2], batch: &mut GraphBatch) {
        let p = &self.params;
        let r2 = p.radius * p.radius;
        let inv_r = 1.0 / p.radius;
        for (d, coord) in self.xyz.iter_mut().enumerate() {
            coord.clear();
            coord.extend(self.pos.chunks_exact(3).map(|q| q[d]));
        }
        self.d2.resize(n, 0.0);
        self.near.resize(n, 0);
        let [xs, ys, zs] = &self.xyz;
        let shared = p.max_pusher_neighbors == 0;
        for i in 0..n {
            batch.recv_start.push(batch.receivers.len() as u32);
            if i >= n_obj {
                continue; // pusher nodes receive nothing
            }
            let at = [self.pos[i * 3], self.pos[i * 3 + 1], self.pos[i * 3 + 2]];
            let count = within_radius(self.simd.0, at, (xs, ys, zs), r2, &mut self.d2, &mut self.near);
            self.keys.clear();
            self.pusher_keys.clear();
            let ci = self.cell[i];
            for &j in &self.near[..count] {
                let j = j as usize;
                if j == i || !hash_visits(ci, self.cell[j], self.bucket[j], mask) {
                    continue;
                }
                let key = neighbour_key(self.d2[j], j);
                if j < n_obj || shared { self.keys.push(key) } else { self.pusher_keys.push(key) }
            }
            keep_least_in_order(&mut self.keys, p.max_neighbors, &mut self.select);
            keep_least_in_order(&mut self.pusher_keys, p.max_pusher_neighbors, &mut self.select);
            // Object senders precede pusher senders (j < n_obj), so this is node order.
            let gi = first + i;
            for &key in self.keys.iter().chain(&self.pusher_keys) {
                push_edge(batch, gi, first + key_node(key), inv_r, cs);
            }
            if !self.root_of.is_empty() {
                push_edge(batch, gi, first + n + self.root_of[i] as usize, inv_r, cs);
            }
        }
    }

    /// [`GraphBuilder::build_edges`]' spatial hash (cells and buckets in
    /// `self.cell`, `self.bucket`, a table of `table` buckets): nodes
    /// counting-sorted by bucket, each receiver's candidates gathered from the
    /// distinct buckets of its 27 neighbouring cells.
    fn hashed_edges(
        &mut self,
        first: usize,
        n: usize,
        n_obj: usize,
        table: usize,
        cs: [f32; 2],
        batch: &mut GraphBatch,
    ) {
        let p = &self.params;
        let r2 = p.radius * p.radius;
        let inv_r = 1.0 / p.radius;
        let mask = (table - 1) as u32;
        let pos = &self.pos;
        // Counting sort of nodes into hashed cells of side `radius`.
        self.bucket_start.clear();
        self.bucket_start.resize(table + 1, 0);
        for &b in &self.bucket {
            self.bucket_start[b as usize + 1] += 1;
        }
        for i in 0..table {
            self.bucket_start[i + 1] += self.bucket_start[i];
        }
        self.order.clear();
        self.order.resize(n, 0);
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.bucket_start[..table]);
        for (i, &b) in self.bucket.iter().enumerate() {
            self.order[self.cursor[b as usize] as usize] = i as u32;
            self.cursor[b as usize] += 1;
        }
        for i in 0..n {
            batch.recv_start.push(batch.receivers.len() as u32);
            if i >= n_obj {
                continue; // pusher nodes receive nothing
            }
            self.candidates.clear();
            let c = self.cell[i];
            let mut seen = [u32::MAX; 27];
            let mut n_seen = 0;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        // Saturating: non-finite or huge positions give cells at the i32 range's ends.
                        let b = hash_cell(
                            [c[0].saturating_add(dx), c[1].saturating_add(dy), c[2].saturating_add(dz)],
                            mask,
                        );
                        if seen[..n_seen].contains(&b) {
                            continue;
                        }
                        seen[n_seen] = b;
                        n_seen += 1;
                        let (s0, s1) =
                            (self.bucket_start[b as usize] as usize, self.bucket_start[b as usize + 1] as usize);
                        for &j in &self.order[s0..s1] {
                            let j = j as usize;
                            if j == i {
                                continue;
                            }
                            let d2 = (0..3).map(|d| (pos[i * 3 + d] - pos[j * 3 + d]).powi(2)).sum::<f32>();
                            if d2 < r2 {
                                self.candidates.push((d2, j as u32));
                            }
                        }
                    }
                }
            }
            if p.max_pusher_neighbors > 0 {
                self.pusher_candidates.clear();
                self.pusher_candidates.extend(self.candidates.iter().filter(|c| c.1 as usize >= n_obj));
                self.candidates.retain(|c| (c.1 as usize) < n_obj);
                keep_nearest(&mut self.pusher_candidates, p.max_pusher_neighbors);
            }
            keep_nearest(&mut self.candidates, p.max_neighbors);
            self.candidates.append(&mut self.pusher_candidates);
            self.candidates.sort_unstable_by_key(|c| c.1);
            let gi = first + i;
            for &(_, j) in &self.candidates {
                push_edge(batch, gi, first + j as usize, inv_r, cs);
            }
            if !self.root_of.is_empty() {
                push_edge(batch, gi, first + n + self.root_of[i] as usize, inv_r, cs);
            }
        }
    }
}

/// Keeps the `k` nearest candidates (ties by index).
fn keep_nearest(candidates: &mut Vec<(f32, u32)>, k: usize) {
    if candidates.len() > k {
        candidates.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        candidates.truncate(k);
    }
}

/// Appends the edge `gj → gi` with its features (see the module docs), the
/// relative position in the frame of heading `cs`.
fn push_edge(batch: &mut GraphBatch, gi: usize, gj: usize, inv_r: f32, cs: [f32; 2]) {
    batch.receivers.push(gi as u32);
    batch.senders.push(gj as u32);
    let pi = &batch.positions[gi * 3..gi * 3 + 3];
    let pj = &batch.positions[gj * 3..gj * 3 + 3];
    let same = batch.instance[gi] == batch.instance[gj];
    let kind = |g: usize| {
        if batch.is_object[g] {
            [1.0, 0.0]
        } else if batch.instance[g] == PUSHER_INSTANCE {
            [0.0, 1.0]
        } else {
            [0.0, 0.0]
        }
    };
    let (kr, ks) = (kind(gi), kind(gj));
    let rel =
        if cs == IDENTITY { [pi[0] - pj[0], pi[1] - pj[1]] } else { turn_back([pi[0] - pj[0], pi[1] - pj[1]], cs) };
    batch.edge_features.extend_from_slice(&[
        rel[0] * inv_r,
        rel[1] * inv_r,
        (pi[2] - pj[2]) * inv_r,
        f32::from(u8::from(same)),
        kr[0],
        kr[1],
        ks[0],
        ks[1],
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field of a batch, floats as bits.
    fn contents(b: &GraphBatch) -> Vec<Vec<u64>> {
        let f = |v: &[f32]| v.iter().map(|x| u64::from(x.to_bits())).collect::<Vec<_>>();
        let u = |v: &[u32]| v.iter().map(|&x| u64::from(x)).collect::<Vec<_>>();
        vec![
            f(&b.positions),
            u(&b.instance),
            b.is_object.iter().map(|&x| u64::from(x)).collect(),
            f(&b.node_features),
            f(&b.edge_features),
            u(&b.receivers),
            u(&b.senders),
            u(&b.recv_start),
            b.scene_start.iter().map(|&x| x as u64).collect(),
            b.scene_objects.iter().map(|&x| x as u64).collect(),
            u(&b.roots),
            u(&b.root_start),
            u(&b.root_members),
            b.scene_heading.iter().flat_map(|h| h.map(|x| u64::from(x.to_bits()))).collect(),
        ]
    }

    fn build(params: &GraphParams, search: Search, level: SimdLevel, scenes: &[GraphInput<'_>]) -> GraphBatch {
        let mut builder = GraphBuilder::new(params.clone()).expect("builder").with_simd(level);
        builder.search = search;
        let mut batch = GraphBatch::default();
        builder.build(scenes, &mut batch).expect("build");
        batch
    }

    /// The direct search against the spatial hash, at every SIMD level:
    /// the same batches bit for bit.
    fn assert_same_graphs(params: &GraphParams, scenes: &[GraphInput<'_>], what: &str) -> GraphBatch {
        let want = build(params, Search::Hash, SimdLevel::Scalar, scenes);
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512].map(SimdLevel::at_most) {
            let got = build(params, Search::Direct, level, scenes);
            assert_eq!(contents(&got), contents(&want), "{what}, {level:?}");
        }
        want
    }

    struct Lcg(u64);
    impl Lcg {
        fn unit(&mut self) -> f32 {
            self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// Random scenes of every size up to past the direct search's limit:
    /// keypoints packed closer than the radius (far more candidates than
    /// `max_neighbors`), some snapped to cell borders (multiples of the
    /// radius) and some in pairs exactly the radius apart, with the pusher
    /// among them, for the default and the legacy rules in both frames.
    #[test]
    fn direct_search_matches_the_spatial_hash() {
        let mut rng = Lcg(5);
        // A radius that is a power of two: multiples of it are exact and a
        // pair on the lattice is exactly `radius` apart (`d² = radius²`).
        for radius in [0.0625f32, 0.06] {
            let mut params = vec![
                GraphParams { radius, ..GraphParams::default() },
                GraphParams { radius, frame: GraphFrame::Push, max_pusher_neighbors: 3, ..GraphParams::default() },
                GraphParams::legacy(radius, 4, 0.02, PusherShape::rod(0.01, 8)),
                GraphParams { radius, instance_roots: false, max_neighbors: 1, ..GraphParams::default() },
            ];
            params.push(GraphParams { pusher: PusherShape::paddle(0.01, 0.12, 12), ..params[1].clone() });
            for p in &params {
                for n in [1usize, 2, 7, 40, 130, 600] {
                    let extent = radius * (n as f32).cbrt();
                    let mut objects = Vec::with_capacity(3 * n);
                    for i in 0..n {
                        let q: [f32; 3] = std::array::from_fn(|_| (rng.unit() - 0.5) * extent);
                        let q = match i % 5 {
                            // On cell borders.
                            0 => q.map(|v| (v / radius).round() * radius),
                            // Exactly the radius from the previous point along x.
                            1 => {
                                let prev = &objects[objects.len() - 3..];
                                [prev[0] + radius, prev[1], prev[2]]
                            }
                            _ => q,
                        };
                        objects.extend_from_slice(&q);
                    }
                    let ids: Vec<u32> = (0..n as u32).map(|i| i % 3).collect();
                    let scenes: Vec<GraphInput> = (0..3)
                        .map(|k| GraphInput {
                            objects: &objects,
                            instance_ids: &ids,
                            pusher: [0.01 * k as f32, -0.5 * radius, 0.0],
                            pusher_displacement: [0.02, 0.01 * k as f32, 0.0],
                        })
                        .collect();
                    let batch = assert_same_graphs(p, &scenes, &format!("{p:?}, {n} keypoints"));
                    let least = scenes.len() * n * p.max_neighbors.min(3) / 2;
                    if n >= 40 {
                        assert!(batch.num_edges() > least, "{n} keypoints: only {} edges", batch.num_edges());
                    }
                }
            }
        }
    }

    /// A pair exactly the radius apart (a power of two, so `d² = radius²`
    /// exactly) is not connected; one float step closer it is, across a
    /// cell border, in both searches.
    #[test]
    fn pairs_at_the_radius() {
        let radius = 0.0625f32;
        let params = GraphParams { radius, instance_roots: false, ..GraphParams::default() };
        for (b, edges) in [(radius, 0), (f32::from_bits(radius.to_bits() - 1), 2)] {
            let objects = [0.0, 0.0, 0.0, b, 0.0, 0.0];
            let scene = GraphInput {
                objects: &objects,
                instance_ids: &[0, 1],
                pusher: [9.0, 0.0, 0.0],
                pusher_displacement: [0.0; 3],
            };
            let batch = assert_same_graphs(&params, &[scene], &format!("a pair {b} apart"));
            assert_eq!(batch.num_edges(), edges, "a pair {b} apart");
        }
        // The second point on a border: cells 0 and 1, and -1 and 0.
        for x in [0.03125f32, -0.03125] {
            let objects = [x, 0.0, 0.0, x + radius / 2.0, 0.0, 0.0];
            let scene = GraphInput {
                objects: &objects,
                instance_ids: &[0, 0],
                pusher: [9.0, 0.0, 0.0],
                pusher_displacement: [0.0; 3],
            };
            assert_eq!(assert_same_graphs(&params, &[scene], "across a border").num_edges(), 2);
        }
    }

    /// `hash_visits` is true for the 27 neighbouring cells and for a far
    /// cell that shares a bucket with one of them, false for other far cells.
    #[test]
    fn hash_visits_follows_the_buckets() {
        let mask = 15;
        let ci = [3, -2, 7];
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let cj = [ci[0] + dx, ci[1] + dy, ci[2] + dz];
                    assert!(hash_visits(ci, cj, hash_cell(cj, mask), mask));
                }
            }
        }
        let near: Vec<u32> =
            (0..27).map(|k| hash_cell([ci[0] + k / 9 - 1, ci[1] + k / 3 % 3 - 1, ci[2] + k % 3 - 1], mask)).collect();
        let (mut colliding, mut apart) = (0, 0);
        for x in 10..40 {
            let cj = [x, 5, -9];
            let b = hash_cell(cj, mask);
            assert_eq!(hash_visits(ci, cj, b, mask), near.contains(&b));
            if near.contains(&b) { colliding += 1 } else { apart += 1 }
        }
        assert!(colliding > 0 && apart > 0, "{colliding} colliding, {apart} apart");
    }

    /// `keep_least_in_order` keeps the `k` least keys in their order, as
    /// sorting all of them and taking the first `k` does.
    #[test]
    fn keep_least_in_order_keeps_order() {
        let mut rng = Lcg(17);
        let mut scratch = Vec::new();
        for m in [0usize, 1, 5, 10, 11, 40, 200] {
            for k in [1usize, 3, 10, 64] {
                let mut keys: Vec<u64> = (0..m).map(|j| neighbour_key((rng.unit() * 4.0).floor() * 0.25, j)).collect();
                let mut want = keys.clone();
                want.sort_unstable();
                want.truncate(k);
                want.sort_unstable_by_key(|&key| key_node(key));
                keep_least_in_order(&mut keys, k, &mut scratch);
                assert_eq!(keys, want, "{m} keys, k {k}");
            }
        }
        let mut keys =
            vec![neighbour_key(0.5, 0), neighbour_key(0.25, 3), neighbour_key(0.5, 4), neighbour_key(0.0, 9)];
        keep_least_in_order(&mut keys, 3, &mut scratch);
        assert_eq!(keys.iter().map(|&k| key_node(k)).collect::<Vec<_>>(), [0, 3, 9]);
        keep_least_in_order(&mut keys, 5, &mut scratch);
        assert_eq!(keys.len(), 3);
        keep_least_in_order(&mut keys, 0, &mut scratch);
        assert!(keys.is_empty());
    }
}
