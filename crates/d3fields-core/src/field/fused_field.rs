//! [`Field`]: the fused descriptor field over a set of views, evaluated in f32
//! with SIMD and threads.

use std::sync::Arc;

use half::f16;
use rayon::prelude::*;

use super::accumulate::{Element, MAX_ROWS, Store};
use super::backward::Upstream;
use super::describe::{Outputs, Sources};
use super::geometry::geometry_chunk;
use super::projection::{Consts, ViewKernel, relative_depth};
use super::reference::{self, ReferenceSample};
use crate::error::{Error, Result, check_len};
use crate::limits;
use crate::params::FieldParams;
use crate::projection::Projection;
use crate::simd::SimdLevel;
use crate::view::{DescriptorStorage, View};

/// Points per parallel task.
const CHUNK_GEOMETRY: usize = 8192;
const CHUNK_DESCRIBE: usize = 64;
const CHUNK_BACKWARD: usize = 32;

/// Descriptor outputs larger than this are written with non-temporal stores.
const STREAMING_BYTES: usize = 32 << 20;

/// The most views a field takes.
pub const MAX_VIEWS: usize = MAX_ROWS / 4;

/// `d` and `valid` at every query point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geometry {
    /// Truncated signed distance, metres (μ where invalid).
    pub d: Vec<f32>,
    /// Whether any view observes the point.
    pub valid: Vec<bool>,
}

/// Which outputs [`Field::query`] computes besides `d` and `valid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueryOutputs {
    /// Descriptors `f` (N × C). Default on.
    pub features: bool,
    /// Instance probabilities `p` (N × M). Default on.
    pub masks: bool,
    /// Colour (N × 3). Default off; an error if the views carry no colour.
    pub color: bool,
}

impl Default for QueryOutputs {
    fn default() -> Self {
        Self { features: true, masks: true, color: false }
    }
}

/// The field at the queried points, row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    /// Truncated signed distance, metres.
    pub d: Vec<f32>,
    /// Validity.
    pub valid: Vec<bool>,
    /// `N × C` descriptors, if asked for.
    pub features: Option<Vec<f32>>,
    /// `N × M` instance probabilities, if asked for.
    pub masks: Option<Vec<f32>>,
    /// `N × 3` colour, if asked for.
    pub color: Option<Vec<f32>>,
}

/// Upstream gradients for [`Field::backward`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Cotangents<'a> {
    /// `∂L/∂d`, N values (empty = zero).
    pub grad_d: &'a [f32],
    /// `∂L/∂f`, N × C values (empty = zero).
    pub grad_f: &'a [f32],
    /// `∂L/∂p`, N × M values (empty = zero).
    pub grad_p: &'a [f32],
}

/// The fused D³Fields field over a set of views: `F(x) → (d, f, p)` and colour.
///
/// The equations are in [`super::reference`]; this type evaluates them in
/// f32, vectorised across points (geometry) or channels (descriptors) with the
/// instruction set detected at run time, on rayon's thread pool.
#[derive(Debug, Clone)]
pub struct Field {
    views: Vec<View>,
    params: FieldParams,
    kernels: Vec<ViewKernel>,
    /// Per view, `r' − t_z` (NaN = no reading); see `projection.rs`. Shared
    /// with projected fields.
    depths_rel: Arc<Vec<Vec<f32>>>,
    channels: usize,
    instances: usize,
    has_color: bool,
    simd: SimdLevel,
}

impl Field {
    /// A field over `views` (1 to [`MAX_VIEWS`]), which must agree on the
    /// descriptor channel count and storage, the instance count, and whether
    /// they carry colour. `mu` must be positive and finite, `delta` finite and
    /// non-negative.
    ///
    /// ```
    /// use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, View};
    /// use nalgebra::Matrix4;
    /// // A camera at the origin looking along +z at a wall 1 m away.
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let view = View::new(
    ///     Camera::new(k, Matrix4::identity()).unwrap(),
    ///     vec![1.0; 16],
    ///     DescriptorMap::new(1, 1, 2, vec![0.5, -0.5]).unwrap(),
    ///     InstanceMasks::labels(vec![1; 16], 2).unwrap(),
    /// ).unwrap();
    /// let field = Field::new(vec![view], FieldParams::default()).unwrap();
    /// let g = field.geometry(&[[0.0, 0.0, 0.99]]).unwrap();
    /// assert!(g.valid[0] && (g.d[0] - 0.01).abs() < 1e-5);
    /// ```
    pub fn new(views: Vec<View>, params: FieldParams) -> Result<Self> {
        if !(params.mu.is_finite() && params.mu > 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "mu",
                reason: format!("must be positive and finite, got {}", params.mu),
            });
        }
        if !(params.delta.is_finite() && params.delta >= 0.0) {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "delta",
                reason: format!("must be finite and ≥ 0, got {}", params.delta),
            });
        }
        crate::params::check_depth_range(params.min_depth_m, params.max_depth_m)?;
        if let Some(n) = &params.noise_truncation {
            n.validate()?;
        }
        let first = views.first().ok_or(Error::NoViews)?;
        if views.len() > MAX_VIEWS {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "views",
                reason: format!("at most {MAX_VIEWS} views, got {}", views.len()),
            });
        }
        let channels = first.descriptors().channels();
        let instances = first.masks().num_instances();
        let f16_storage = matches!(first.descriptors().storage(), DescriptorStorage::F16(_));
        let has_color = first.color().is_some();
        for (i, v) in views.iter().enumerate().skip(1) {
            let mismatch =
                |what, expected: String, actual: String| Error::InconsistentViews { view: i, what, expected, actual };
            if v.descriptors().channels() != channels {
                return Err(mismatch(
                    "descriptor channels",
                    channels.to_string(),
                    v.descriptors().channels().to_string(),
                ));
            }
            if v.masks().num_instances() != instances {
                return Err(mismatch("instance count", instances.to_string(), v.masks().num_instances().to_string()));
            }
            let f16_here = matches!(v.descriptors().storage(), DescriptorStorage::F16(_));
            if f16_here != f16_storage {
                let name = |h: bool| if h { "f16".to_string() } else { "f32".to_string() };
                return Err(mismatch("descriptor storage", name(f16_storage), name(f16_here)));
            }
            if v.color().is_some() != has_color {
                return Err(mismatch("colour presence", has_color.to_string(), v.color().is_some().to_string()));
            }
        }
        let kernels = views.iter().map(ViewKernel::new).collect();
        let depths_rel = Arc::new(views.iter().map(|v| relative_depth(v, &params)).collect());
        Ok(Self { views, params, kernels, depths_rel, channels, instances, has_color, simd: SimdLevel::detect() })
    }

    /// The field over the same views with every descriptor map replaced by
    /// its projection `P f_i` (`k` channels, f32): its descriptor at any point
    /// is `P f(x)` of this field, exactly (see [`crate::projection`]), while
    /// depth, masks and colour are shared, not copied.
    ///
    /// ```
    /// use d3fields_core::projection::Projection;
    /// use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, View};
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let view = View::new(Camera::new(k, Matrix4::identity()).unwrap(), vec![1.0; 16],
    ///     DescriptorMap::new(1, 1, 2, vec![0.5, -0.5]).unwrap(), InstanceMasks::labels(vec![1; 16], 2).unwrap()).unwrap();
    /// let field = Field::new(vec![view], FieldParams::default()).unwrap();
    /// let diff = Projection::from_matrix(2, 1, vec![1.0, -1.0]).unwrap();
    /// let narrow = field.project(&diff).unwrap();
    /// let x = [[0.0, 0.0, 0.99]];
    /// let wide = field.query(&x, None, Default::default()).unwrap().features.unwrap();
    /// let one = narrow.query(&x, None, Default::default()).unwrap().features.unwrap();
    /// assert!((one[0] - (wide[0] - wide[1])).abs() < 1e-6);
    /// ```
    pub fn project(&self, projection: &Projection) -> Result<Self> {
        let maps =
            self.views.par_iter().map(|v| projection.project_map(v.descriptors())).collect::<Result<Vec<_>>>()?;
        let views =
            self.views.iter().zip(maps).map(|(v, map)| v.with_descriptor_map(map)).collect::<Result<Vec<_>>>()?;
        Ok(Self {
            views,
            params: self.params,
            kernels: self.kernels.clone(),
            depths_rel: Arc::clone(&self.depths_rel),
            channels: projection.channels_out(),
            instances: self.instances,
            has_color: self.has_color,
            simd: self.simd,
        })
    }

    /// The same field using at most `level` (to test or benchmark fallbacks).
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.simd = SimdLevel::at_most(level);
        self
    }

    /// The instruction set in use.
    pub fn simd(&self) -> SimdLevel {
        self.simd
    }
    /// The views.
    pub fn views(&self) -> &[View] {
        &self.views
    }
    /// The parameters.
    pub fn params(&self) -> &FieldParams {
        &self.params
    }
    /// Descriptor channels C.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// Instance channels M.
    pub fn instances(&self) -> usize {
        self.instances
    }
    /// Whether the views carry colour.
    pub fn has_color(&self) -> bool {
        self.has_color
    }

    pub(crate) fn consts(&self) -> Consts {
        Consts::new(&self.params)
    }

    /// Per-view f32 camera constants.
    pub(crate) fn kernels(&self) -> &[ViewKernel] {
        &self.kernels
    }

    /// Per-view `r' − t_z` images (NaN = no reading).
    pub(crate) fn depths_rel(&self) -> &[Vec<f32>] {
        &self.depths_rel
    }

    fn depths(&self) -> Vec<&[f32]> {
        self.depths_rel.iter().map(|d| d.as_slice()).collect()
    }

    /// `d` and `valid` at every point (the geometry pass).
    pub fn geometry(&self, points_in_world: &[[f32; 3]]) -> Result<Geometry> {
        let mut out = Geometry { d: vec![0.0; points_in_world.len()], valid: vec![false; points_in_world.len()] };
        self.geometry_into(points_in_world, &mut out.d, &mut out.valid)?;
        Ok(out)
    }

    /// The geometry pass into preallocated outputs of `points.len()` values.
    pub fn geometry_into(&self, points_in_world: &[[f32; 3]], d: &mut [f32], valid: &mut [bool]) -> Result<()> {
        check_points(points_in_world)?;
        check_len("d", d.len(), points_in_world.len())?;
        check_len("valid", valid.len(), points_in_world.len())?;
        let depths = self.depths();
        let consts = self.consts();
        let run = |p: &[[f32; 3]], d: &mut [f32], v: &mut [bool]| {
            geometry_chunk(self.simd, &self.kernels, &depths, &consts, p, d, v)
        };
        if points_in_world.len() <= CHUNK_GEOMETRY {
            run(points_in_world, d, valid);
        } else {
            points_in_world
                .par_chunks(CHUNK_GEOMETRY)
                .zip(d.par_chunks_mut(CHUNK_GEOMETRY).zip(valid.par_chunks_mut(CHUNK_GEOMETRY)))
                .for_each(|(p, (d, v))| run(p, d, v));
        }
        Ok(())
    }

    /// Errors, as [`Field::query`] would, if querying `n` points for
    /// `outputs` needs an output buffer beyond
    /// [`limits::MAX_BUFFER_BYTES`](crate::limits::MAX_BUFFER_BYTES); a
    /// caller holding the points in another form (a binding) can check this
    /// before converting them.
    ///
    /// ```
    /// use d3fields_core::{Field, FieldParams, QueryOutputs};
    /// use d3fields_core::synthetic::w1_views;
    /// let field = Field::new(w1_views(8, 0).unwrap(), FieldParams::default()).unwrap();
    /// assert!(field.check_query_size(1000, QueryOutputs::default()).is_ok());
    /// assert!(field.check_query_size(1 << 40, QueryOutputs::default()).is_err());
    /// ```
    pub fn check_query_size(&self, n: usize, outputs: QueryOutputs) -> Result<()> {
        self.output_lens(n, outputs).map(|_| ())
    }

    /// The lengths of the features, masks and colour outputs of `n` points
    /// (0 for those not asked for), checked against the buffer cap.
    fn output_lens(&self, n: usize, outputs: QueryOutputs) -> Result<[usize; 3]> {
        let len = |asked: bool, what: &str, width: usize| -> Result<usize> {
            if asked { limits::buffer_len("points_in_world", what, &[n, width], 4) } else { Ok(0) }
        };
        Ok([
            len(outputs.features, "the features output (points × channels)", self.channels)?,
            len(outputs.masks, "the masks output (points × instances)", self.instances)?,
            len(outputs.color, "the colour output", 3)?,
        ])
    }

    /// The field at the points (all of them, or `indices` into them, in that
    /// order): `d`, `valid` and the outputs asked for.
    pub fn query(
        &self,
        points_in_world: &[[f32; 3]],
        indices: Option<&[usize]>,
        outputs: QueryOutputs,
    ) -> Result<Samples> {
        let gathered;
        let points = match indices {
            Some(idx) => {
                if let Some(bad) = idx.iter().position(|&i| i >= points_in_world.len()) {
                    return Err(Error::InvalidValue {
                        location: String::new(),
                        argument: "indices",
                        reason: format!(
                            "index {} at position {bad} is out of range for {} points",
                            idx[bad],
                            points_in_world.len()
                        ),
                    });
                }
                gathered = idx.iter().map(|&i| points_in_world[i]).collect::<Vec<_>>();
                &gathered[..]
            }
            None => points_in_world,
        };
        if outputs.color && !self.has_color {
            return Err(Error::Missing("colour"));
        }
        let [features_len, masks_len, color_len] = self.output_lens(points.len(), outputs)?;
        let output = |len: usize| limits::try_filled("points_in_world", len, 0.0f32);
        let mut features = output(features_len)?;
        let mut masks = output(masks_len)?;
        let mut color = output(color_len)?;
        let geometry = self.geometry(points)?;
        if outputs.features || outputs.masks || outputs.color {
            self.describe_into(points, &mut features, &mut masks, &mut color)?;
        }
        Ok(Samples {
            d: geometry.d,
            valid: geometry.valid,
            features: outputs.features.then_some(features),
            masks: outputs.masks.then_some(masks),
            color: outputs.color.then_some(color),
        })
    }

    /// The descriptor pass into preallocated outputs: `features` N × C,
    /// `masks` N × M, `color` N × 3; pass an empty slice to skip one.
    pub fn describe_into(
        &self,
        points_in_world: &[[f32; 3]],
        features: &mut [f32],
        masks: &mut [f32],
        color: &mut [f32],
    ) -> Result<()> {
        check_points(points_in_world)?;
        self.check_describe_outputs(points_in_world.len(), features.len(), masks.len(), color.len())?;
        // Outputs far beyond the caches are written with non-temporal stores.
        let store = if features.len() * 4 > STREAMING_BYTES { Store::Streaming } else { Store::Cached };
        match self.storage() {
            Storage::F32(data) => self.sources(data, store).describe_all(points_in_world, features, masks, color),
            Storage::F16(data) => self.sources(data, store).describe_all(points_in_world, features, masks, color),
        }
        Ok(())
    }

    /// The descriptor pass with f16 descriptors out: as
    /// [`Field::describe_into`], each chunk of points fused in f32 into a
    /// cache-sized scratch buffer and rounded to the nearest f16 on the way
    /// out, so a wide output (`N × C`) takes half the bytes to write and keep.
    /// `masks` and `color` stay f32.
    ///
    /// ```
    /// use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, View};
    /// use half::f16;
    /// use nalgebra::Matrix4;
    /// let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4).unwrap();
    /// let view = View::new(Camera::new(k, Matrix4::identity()).unwrap(), vec![1.0; 16],
    ///     DescriptorMap::new(1, 1, 2, vec![0.5, -0.25]).unwrap(), InstanceMasks::labels(vec![1; 16], 2).unwrap()).unwrap();
    /// let field = Field::new(vec![view], FieldParams::default()).unwrap();
    /// let mut f = [f16::ZERO; 2];
    /// field.describe_into_f16(&[[0.0, 0.0, 0.99]], &mut f, &mut [], &mut []).unwrap();
    /// assert!((f[0].to_f32() - 0.5).abs() < 1e-3 && (f[1].to_f32() + 0.25).abs() < 1e-3);
    /// ```
    pub fn describe_into_f16(
        &self,
        points_in_world: &[[f32; 3]],
        features: &mut [f16],
        masks: &mut [f32],
        color: &mut [f32],
    ) -> Result<()> {
        check_points(points_in_world)?;
        let n = points_in_world.len();
        check_len("features", features.len(), n * self.channels)?;
        self.check_describe_outputs(n, features.len(), masks.len(), color.len())?;
        match self.storage() {
            Storage::F32(data) => {
                self.sources(data, Store::Cached).describe_all_f16(points_in_world, features, masks, color)
            }
            Storage::F16(data) => {
                self.sources(data, Store::Cached).describe_all_f16(points_in_world, features, masks, color)
            }
        }
        Ok(())
    }

    /// The descriptor passes' output lengths for `n` points (`N × C`,
    /// `N × M`, `N × 3`; 0 = not asked for), and colour only from views
    /// that carry it.
    fn check_describe_outputs(&self, n: usize, features: usize, masks: usize, color: usize) -> Result<()> {
        for (name, len, width) in
            [("features", features, self.channels), ("masks", masks, self.instances), ("color", color, 3)]
        {
            if len != 0 {
                check_len(name, len, n * width)?;
            }
        }
        if color != 0 && !self.has_color {
            return Err(Error::Missing("colour"));
        }
        Ok(())
    }

    /// `∂L/∂x` for every point, given the upstream gradients (the
    /// vector–Jacobian product; see [`super::backward`] for the maths).
    /// Invalid points get zero.
    pub fn backward(&self, points_in_world: &[[f32; 3]], cotangents: Cotangents<'_>) -> Result<Vec<[f32; 3]>> {
        let mut out = vec![[0.0; 3]; points_in_world.len()];
        self.backward_into(points_in_world, cotangents, &mut out)?;
        Ok(out)
    }

    /// [`Field::backward`] into a preallocated output.
    pub fn backward_into(
        &self,
        points_in_world: &[[f32; 3]],
        cotangents: Cotangents<'_>,
        grad_x: &mut [[f32; 3]],
    ) -> Result<()> {
        check_points(points_in_world)?;
        let n = points_in_world.len();
        check_len("grad_x", grad_x.len(), n)?;
        let zeros;
        let grad_d = if cotangents.grad_d.is_empty() {
            zeros = vec![0.0; n];
            &zeros[..]
        } else {
            check_len("grad_d", cotangents.grad_d.len(), n)?;
            cotangents.grad_d
        };
        if !cotangents.grad_f.is_empty() {
            check_len("grad_f", cotangents.grad_f.len(), n * self.channels)?;
        }
        if !cotangents.grad_p.is_empty() {
            check_len("grad_p", cotangents.grad_p.len(), n * self.instances)?;
        }
        for (name, g) in [("grad_d", grad_d), ("grad_f", cotangents.grad_f), ("grad_p", cotangents.grad_p)] {
            if let Some(k) = g.iter().position(|v| !v.is_finite()) {
                return Err(Error::InvalidValue {
                    location: String::new(),
                    argument: name,
                    reason: format!("element {k} is not finite"),
                });
            }
        }
        let cot = Cotangents { grad_d, ..cotangents };
        match self.storage() {
            Storage::F32(data) => self.sources(data, Store::Cached).backward_all(points_in_world, cot, grad_x),
            Storage::F16(data) => self.sources(data, Store::Cached).backward_all(points_in_world, cot, grad_x),
        }
        Ok(())
    }

    /// The field at `points` by the scalar f64 reference implementation
    /// ([`super::reference::evaluate`]): slow, for tests and reading.
    pub fn reference(&self, points_in_world: &[[f64; 3]]) -> Vec<ReferenceSample> {
        points_in_world.iter().map(|&x| reference::evaluate(&self.views, &self.params, x)).collect()
    }

    pub(crate) fn storage(&self) -> Storage<'_> {
        // Field::new checked that every view uses the same storage.
        let (mut f32s, mut f16s) = (Vec::new(), Vec::new());
        for v in &self.views {
            match v.descriptors().storage() {
                DescriptorStorage::F32(d) => f32s.push(d.as_slice()),
                DescriptorStorage::F16(d) => f16s.push(d.as_slice()),
            }
        }
        if f16s.is_empty() { Storage::F32(f32s) } else { Storage::F16(f16s) }
    }

    fn sources<'a, T: Element>(&'a self, data: Vec<&'a [T]>, store: Store) -> Sources<'a, T> {
        Sources {
            kernels: &self.kernels,
            views: &self.views,
            depths_rel: &self.depths_rel,
            descriptor_data: data,
            consts: self.consts(),
            channels: self.channels,
            instances: self.instances,
            simd: self.simd,
            store,
        }
    }
}

/// The views' descriptor data, borrowed, in its storage type.
pub(crate) enum Storage<'a> {
    F32(Vec<&'a [f32]>),
    F16(Vec<&'a [f16]>),
}

impl<T: Element> Sources<'_, T> {
    fn describe_all(&self, points: &[[f32; 3]], features: &mut [f32], masks: &mut [f32], color: &mut [f32]) {
        let (c, m) = (self.channels, self.instances);
        let chunks = points.len().div_ceil(CHUNK_DESCRIBE);
        if chunks <= 1 {
            self.describe_chunk(points, Outputs { features, masks, color });
            return;
        }
        // Split every output into per-chunk pieces (empty outputs give empty pieces).
        let (fs, ms, cs) =
            (split_rows(features, c, chunks), split_rows(masks, m, chunks), split_rows(color, 3, chunks));
        points
            .par_chunks(CHUNK_DESCRIBE)
            .zip(fs.into_par_iter().zip(ms.into_par_iter().zip(cs.into_par_iter())))
            .for_each(|(p, (features, (masks, color)))| self.describe_chunk(p, Outputs { features, masks, color }));
    }
}

impl<T: Element> Sources<'_, T> {
    /// [`Sources::describe_all`] with f16 descriptors out, through an f32
    /// scratch buffer per task.
    fn describe_all_f16(&self, points: &[[f32; 3]], features: &mut [f16], masks: &mut [f32], color: &mut [f32]) {
        use half::slice::HalfFloatSliceExt;
        let (c, m) = (self.channels, self.instances);
        let chunks = points.len().div_ceil(CHUNK_DESCRIBE);
        let (ms, cs) = (split_rows(masks, m, chunks), split_rows(color, 3, chunks));
        points
            .par_chunks(CHUNK_DESCRIBE)
            .zip(features.par_chunks_mut(CHUNK_DESCRIBE * c).zip(ms.into_par_iter().zip(cs.into_par_iter())))
            .for_each_init(Vec::new, |scratch: &mut Vec<f32>, (p, (out, (masks, color)))| {
                scratch.resize(p.len() * c, 0.0);
                self.describe_chunk(p, Outputs { features: scratch, masks, color });
                out.convert_from_f32_slice(scratch);
            });
    }

    fn backward_all(&self, points: &[[f32; 3]], cot: Cotangents<'_>, out: &mut [[f32; 3]]) {
        let (c, m) = (self.channels, self.instances);
        out.par_chunks_mut(CHUNK_BACKWARD).zip(points.par_chunks(CHUNK_BACKWARD)).enumerate().for_each(
            |(k, (o, p))| {
                let up = Upstream {
                    grad_d: piece(cot.grad_d, 1, k),
                    grad_f: piece(cot.grad_f, c, k),
                    grad_p: piece(cot.grad_p, m, k),
                };
                self.backward_chunk(p, up, o);
            },
        );
    }
}

/// `chunks` pieces of `CHUNK_DESCRIBE` rows of `width` values (empty pieces for an empty buffer).
fn split_rows(buf: &mut [f32], width: usize, chunks: usize) -> Vec<&mut [f32]> {
    if buf.is_empty() {
        (0..chunks).map(|_| <&mut [f32]>::default()).collect()
    } else {
        buf.chunks_mut(CHUNK_DESCRIBE * width).collect()
    }
}

/// Rows `k·CHUNK_BACKWARD..` of an upstream gradient of `width` values per point (empty stays empty).
fn piece(g: &[f32], width: usize, k: usize) -> &[f32] {
    if g.is_empty() { &[] } else { &g[k * CHUNK_BACKWARD * width..((k + 1) * CHUNK_BACKWARD * width).min(g.len())] }
}

fn check_points(points: &[[f32; 3]]) -> Result<()> {
    if let Some(k) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::InvalidValue {
            location: format!("point {k}: "),
            argument: "points_in_world",
            reason: format!("{:?} is not finite", points[k]),
        });
    }
    Ok(())
}
