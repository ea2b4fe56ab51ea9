//! The particle graph the dynamics network runs on: nodes (object keypoints and
//! pusher points), edges built each step with a spatial hash, and the node and
//! edge input features.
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

/// Builds [`GraphBatch`]es, keeping its spatial-hash buffers between calls.
#[derive(Clone, Debug, Default)]
pub struct GraphBuilder {
    params: GraphParams,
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

    /// The parameters.
    pub fn params(&self) -> &GraphParams {
        &self.params
    }

    /// Clears `batch` and fills it with `scenes` (reusing its memory).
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
    fn build_edges(&mut self, first: usize, n: usize, n_obj: usize, cs: [f32; 2], batch: &mut GraphBatch) {
        let p = &self.params;
        let r2 = p.radius * p.radius;
        let inv_r = 1.0 / p.radius;
        self.pos.clear();
        self.pos.extend_from_slice(&batch.positions[first * 3..(first + n) * 3]);
        let pos = &self.pos;
        // Counting sort of nodes into hashed cells of side `radius`.
        let table = (2 * n).next_power_of_two().max(16);
        let mask = (table - 1) as u32;
        self.cell.clear();
        self.bucket.clear();
        for i in 0..n {
            let c = [0, 1, 2].map(|d| (pos[i * 3 + d] * inv_r).floor() as i32);
            self.cell.push(c);
            self.bucket.push(hash_cell(c, mask));
        }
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
