//! Point-cloud geometry of the fusion: back-projection, voxel downsampling, DBSCAN, boxes and
//! nearest-neighbour overlap (nnratio).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Point3};
use o3dsim_msgs::frame::Intrinsics;
use o3dsim_msgs::map::{Aabb3, Obb3};

use crate::params::NnBackend;

/// A cloud of points with one colour each (parallel vectors).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ColoredCloud {
    /// Positions, m.
    pub points_m: Vec<[f32; 3]>,
    /// RGB8 colours, one per point.
    pub colors_rgb8: Vec<[u8; 3]>,
}

impl ColoredCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points_m.len()
    }
    /// True when there is no point.
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }
    /// Appends all points of `other`.
    pub fn extend(&mut self, other: &ColoredCloud) {
        self.points_m.extend_from_slice(&other.points_m);
        self.colors_rgb8.extend_from_slice(&other.colors_rgb8);
    }
    /// The points whose indices are listed.
    pub fn select(&self, indices: &[usize]) -> ColoredCloud {
        ColoredCloud {
            points_m: indices.iter().map(|&i| self.points_m[i]).collect(),
            colors_rgb8: indices.iter().map(|&i| self.colors_rgb8[i]).collect(),
        }
    }
}

/// Back-projects pixel `(u, v)` with depth `z_m` into the camera optical frame (z forward).
pub fn pixel_to_camera(intr: &Intrinsics, u: f64, v: f64, z_m: f64) -> Point3<f64> {
    Point3::new((u - intr.cx) * z_m / intr.fx, (v - intr.cy) * z_m / intr.fy, z_m)
}

/// True when a depth value is a usable measurement in `[min_depth_m, max_depth_m]`.
pub fn depth_valid(z_m: f32, min_depth_m: f32, max_depth_m: f32) -> bool {
    z_m.is_finite() && z_m > 0.0 && z_m >= min_depth_m && z_m <= max_depth_m
}

/// Back-projects the selected pixels (row-major indices) with their depth and colour and
/// transforms them into the world with `world_from_camera`; invalid depth is skipped.
///
/// `depth_m` and `color_rgb8` must have `intr.width * intr.height` (x3) entries; pixels outside
/// are skipped.
pub fn backproject_pixels(
    pixels: impl Iterator<Item = usize>,
    intr: &Intrinsics,
    depth_m: &[f32],
    color_rgb8: &[u8],
    world_from_camera: &Isometry3<f64>,
    min_depth_m: f32,
    max_depth_m: f32,
) -> ColoredCloud {
    let w = intr.width as usize;
    if w == 0 {
        return ColoredCloud::default();
    }
    backproject_uv(
        pixels.map(|i| (i % w, i / w)),
        intr,
        depth_m,
        color_rgb8,
        world_from_camera,
        min_depth_m,
        max_depth_m,
    )
}

/// [`backproject_pixels`] for pixels given as `(u, v)` (column, row): no index division.
pub fn backproject_uv(
    pixels: impl Iterator<Item = (usize, usize)>,
    intr: &Intrinsics,
    depth_m: &[f32],
    color_rgb8: &[u8],
    world_from_camera: &Isometry3<f64>,
    min_depth_m: f32,
    max_depth_m: f32,
) -> ColoredCloud {
    let (w, h) = (intr.width as usize, intr.height as usize);
    let mut out = ColoredCloud::default();
    if w == 0 {
        return out;
    }
    let hint = pixels.size_hint();
    let n = hint.1.unwrap_or(hint.0).min(w * h);
    out.points_m.reserve(n);
    out.colors_rgb8.reserve(n);
    // The rotation as a matrix once (the quaternion product per point costs twice as much).
    let r = world_from_camera.rotation.to_rotation_matrix();
    let (r, t) = (r.matrix(), world_from_camera.translation.vector);
    let (fx, fy, cx, cy) = (intr.fx, intr.fy, intr.cx, intr.cy);
    for (u, v) in pixels {
        if u >= w || v >= h {
            continue;
        }
        let idx = v * w + u;
        let Some(&z) = depth_m.get(idx) else { continue };
        if !depth_valid(z, min_depth_m, max_depth_m) {
            continue;
        }
        let z = z as f64;
        let (x, y) = ((u as f64 - cx) * z / fx, (v as f64 - cy) * z / fy);
        let p = [
            r[(0, 0)] * x + r[(0, 1)] * y + r[(0, 2)] * z + t.x,
            r[(1, 0)] * x + r[(1, 1)] * y + r[(1, 2)] * z + t.y,
            r[(2, 0)] * x + r[(2, 1)] * y + r[(2, 2)] * z + t.z,
        ];
        let c = color_rgb8.get(3 * idx..3 * idx + 3).map(|c| [c[0], c[1], c[2]]).unwrap_or([128, 128, 128]);
        out.points_m.push([p[0] as f32, p[1] as f32, p[2] as f32]);
        out.colors_rgb8.push(c);
    }
    out
}

const KEY_BITS: u32 = 21;
const KEY_OFFSET: i64 = 1 << (KEY_BITS - 1);
const KEY_MASK: u64 = (1 << KEY_BITS) - 1;

/// Integer voxel coordinates of `p` for voxels of `1 / inv_voxel` metres.
pub fn voxel_coords(p: &[f32; 3], inv_voxel: f32) -> [i64; 3] {
    p.map(|c| floor_i64(c * inv_voxel))
}

/// `x.floor() as i64` without the libm call (x86-64 has no SSE4.1 `roundss` by default): the
/// same value for every input, NaN (0) and infinities (saturated) included.
#[inline]
pub fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    t.saturating_sub(((t as f32) > x) as i64)
}

/// Packs integer voxel coordinates into one key (21 bits per axis: ±26 km at 2.5 cm voxels).
pub fn pack_voxel(c: [i64; 3]) -> u64 {
    c.iter().fold(0u64, |key, &i| (key << KEY_BITS) | ((i + KEY_OFFSET).clamp(0, KEY_MASK as i64) as u64))
}

/// The packed voxel key of `p` (see [`pack_voxel`]).
pub fn voxel_key(p: &[f32; 3], inv_voxel: f32) -> u64 {
    pack_voxel(voxel_coords(p, inv_voxel))
}

/// A fast, deterministic hasher for packed voxel keys (a splitmix64 finaliser): several times
/// faster than SipHash, and iteration order does not depend on a random seed.
#[derive(Debug, Default, Clone, Copy)]
pub struct VoxelKeyHasher(u64);

impl std::hash::Hasher for VoxelKeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 ^= v;
    }
    fn finish(&self) -> u64 {
        let mut z = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// A hash map keyed by packed voxel keys.
pub type VoxelMap<V> = std::collections::HashMap<u64, V, std::hash::BuildHasherDefault<VoxelKeyHasher>>;

/// Accumulator of one voxel: sums of positions and colours.
#[derive(Debug, Clone, Copy, Default)]
pub struct VoxelAccum {
    sum_m: [f64; 3],
    sum_rgb: [u32; 3],
    count: u32,
}

impl VoxelAccum {
    /// Adds one point.
    pub fn add(&mut self, p: &[f32; 3], c: &[u8; 3]) {
        for k in 0..3 {
            self.sum_m[k] += p[k] as f64;
            self.sum_rgb[k] += c[k] as u32;
        }
        self.count += 1;
    }
    /// Adds everything another accumulator holds.
    pub fn merge(&mut self, other: &VoxelAccum) {
        for k in 0..3 {
            self.sum_m[k] += other.sum_m[k];
            self.sum_rgb[k] += other.sum_rgb[k];
        }
        self.count += other.count;
    }
    /// Mean position and colour.
    pub fn mean(&self) -> ([f32; 3], [u8; 3]) {
        let n = self.count.max(1);
        (
            std::array::from_fn(|k| (self.sum_m[k] / n as f64) as f32),
            std::array::from_fn(|k| (self.sum_rgb[k] / n) as u8),
        )
    }
}

/// A voxel-downsampled cloud that can grow: one point per occupied voxel at the mean of
/// everything inserted into it, plus a voxel hash for O(1) fixed-radius neighbour tests.
#[derive(Debug, Clone)]
pub struct VoxelGrid {
    voxel_size_m: f32,
    inv: f32,
    slots: VoxelMap<u32>,
    accum: Vec<VoxelAccum>,
    cloud: ColoredCloud,
    /// Box of every point inserted (holds every voxel mean).
    lo: [f32; 3],
    hi: [f32; 3],
}

impl VoxelGrid {
    /// An empty grid of `voxel_size_m` voxels.
    pub fn new(voxel_size_m: f32) -> Self {
        Self {
            voxel_size_m,
            inv: 1.0 / voxel_size_m,
            slots: VoxelMap::default(),
            accum: Vec::new(),
            cloud: ColoredCloud::default(),
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
        }
    }

    /// The grid of a cloud.
    pub fn from_cloud(cloud: &ColoredCloud, voxel_size_m: f32) -> Self {
        let mut g = Self::new(voxel_size_m);
        g.slots.reserve(cloud.len() / 2);
        g.extend(cloud);
        g
    }

    /// Voxel size, m.
    pub fn voxel_size_m(&self) -> f32 {
        self.voxel_size_m
    }

    /// Occupied voxels.
    pub fn len(&self) -> usize {
        self.accum.len()
    }

    /// True when no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.accum.is_empty()
    }

    /// The voxel means (positions and colours), in first-insertion order.
    pub fn cloud(&self) -> &ColoredCloud {
        &self.cloud
    }

    /// The voxel means, consuming the grid.
    pub fn into_cloud(self) -> ColoredCloud {
        self.cloud
    }

    fn slot(&mut self, key: u64) -> usize {
        let next = self.accum.len() as u32;
        let slot = *self.slots.entry(key).or_insert(next) as usize;
        if slot == self.accum.len() {
            self.accum.push(VoxelAccum::default());
            self.cloud.points_m.push([0.0; 3]);
            self.cloud.colors_rgb8.push([0; 3]);
        }
        slot
    }

    fn refresh(&mut self, slot: usize) {
        let (p, c) = self.accum[slot].mean();
        self.cloud.points_m[slot] = p;
        self.cloud.colors_rgb8[slot] = c;
    }

    fn grow(&mut self, p: &[f32; 3]) {
        self.lo = std::array::from_fn(|k| self.lo[k].min(p[k]));
        self.hi = std::array::from_fn(|k| self.hi[k].max(p[k]));
    }

    /// Adds one point.
    pub fn insert(&mut self, p: &[f32; 3], c: &[u8; 3]) {
        self.grow(p);
        let slot = self.slot(voxel_key(p, self.inv));
        self.accum[slot].add(p, c);
        self.refresh(slot);
    }

    /// Adds every point of a cloud (consecutive points in one voxel share one look-up; only
    /// the voxels touched are re-averaged).
    pub fn extend(&mut self, cloud: &ColoredCloud) {
        let fresh = self.accum.len();
        let mut touched: Vec<u32> = Vec::new();
        let mut last: Option<(u64, usize)> = None;
        for (p, c) in cloud.points_m.iter().zip(&cloud.colors_rgb8) {
            self.grow(p);
            let key = voxel_key(p, self.inv);
            let slot = match last {
                Some((k, s)) if k == key => s,
                _ => {
                    let s = self.slot(key);
                    if s < fresh {
                        touched.push(s as u32);
                    }
                    last = Some((key, s));
                    s
                }
            };
            self.accum[slot].add(p, c);
        }
        // A slot touched twice is just re-averaged twice (cheaper than sorting them out).
        for slot in touched {
            self.refresh(slot as usize);
        }
        for slot in fresh..self.accum.len() {
            self.refresh(slot);
        }
    }

    /// Adds everything of another grid of the same voxel size (sums, so means stay exact).
    pub fn absorb(&mut self, other: &VoxelGrid) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(other.lo[k]);
            self.hi[k] = self.hi[k].max(other.hi[k]);
        }
        for (key, &oslot) in &other.slots {
            let slot = self.slot(*key);
            self.accum[slot].merge(&other.accum[oslot as usize]);
            self.refresh(slot);
        }
    }

    /// Keeps only the voxels whose flag in `keep` (one per voxel, in [`Self::cloud`] order) is
    /// set; a missing flag keeps its voxel. Returns how many voxels were dropped.
    pub fn retain(&mut self, keep: &[bool]) -> usize {
        let n = self.accum.len();
        let kept: Vec<usize> = (0..n).filter(|&i| keep.get(i).copied().unwrap_or(true)).collect();
        if kept.len() == n {
            return 0;
        }
        let mut g = Self::new(self.voxel_size_m);
        g.slots.reserve(kept.len());
        for &i in &kept {
            let p = self.cloud.points_m[i];
            let slot = g.accum.len();
            g.slots.insert(voxel_key(&p, self.inv), slot as u32);
            g.accum.push(self.accum[i]);
            g.cloud.points_m.push(p);
            g.cloud.colors_rgb8.push(self.cloud.colors_rgb8[i]);
            g.grow(&p);
        }
        *self = g;
        n - kept.len()
    }

    /// True when some voxel mean lies within `radius_m` of `q` (the centre cell first, then the
    /// neighbours: a handful of hash look-ups).
    pub fn has_neighbour(&self, q: &[f32; 3], radius_m: f32) -> bool {
        let r2 = radius_m * radius_m;
        let c = voxel_coords(q, self.inv);
        let near = |cell: [i64; 3]| {
            self.slots.get(&pack_voxel(cell)).is_some_and(|&s| dist_sq(&self.cloud.points_m[s as usize], q) <= r2)
        };
        if near(c) {
            return true;
        }
        let r_vox = radius_m * self.inv;
        if r_vox <= 1.0 {
            // Only the neighbour cells whose box comes within the radius of `q` can hold a
            // mean that near (means lie inside their cells): usually a handful of the 26.
            let o: [f32; 3] = std::array::from_fn(|k| q[k] * self.inv - c[k] as f32);
            let gap = |k: usize, d: i64| match d {
                -1 => o[k].max(0.0),
                1 => (1.0 - o[k]).max(0.0),
                _ => 0.0,
            };
            let r2_vox = r_vox * r_vox * (1.0 + 1e-4);
            for dx in -1..=1i64 {
                let gx = gap(0, dx);
                if gx * gx > r2_vox {
                    continue;
                }
                for dy in -1..=1i64 {
                    let gy = gap(1, dy);
                    if gx * gx + gy * gy > r2_vox {
                        continue;
                    }
                    for dz in -1..=1i64 {
                        let gz = gap(2, dz);
                        if (dx, dy, dz) != (0, 0, 0)
                            && gx * gx + gy * gy + gz * gz <= r2_vox
                            && near([c[0] + dx, c[1] + dy, c[2] + dz])
                        {
                            return true;
                        }
                    }
                }
            }
            return false;
        }
        let r = (r_vox - 1e-4).ceil().max(1.0) as i64;
        for dx in -r..=r {
            for dy in -r..=r {
                for dz in -r..=r {
                    if (dx, dy, dz) != (0, 0, 0) && near([c[0] + dx, c[1] + dy, c[2] + dz]) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// nnratio of `points` against this grid: the share with a voxel mean within `delta_nn_m`
    /// (points outside the grid's box grown by `delta_nn_m` are rejected without a look-up).
    pub fn nnratio_of(&self, points: &[[f32; 3]], delta_nn_m: f32) -> f32 {
        if points.is_empty() || self.cloud.is_empty() {
            return 0.0;
        }
        let (lo, hi) = (self.lo, self.hi);
        let inside = |p: &[f32; 3]| (0..3).all(|k| p[k] >= lo[k] - delta_nn_m && p[k] <= hi[k] + delta_nn_m);
        points.iter().filter(|p| inside(p) && self.has_neighbour(p, delta_nn_m)).count() as f32 / points.len() as f32
    }
}

/// Voxel-downsamples a cloud: one point per occupied voxel of `voxel_size_m`, at the mean of its
/// points with their mean colour (as Open3D's `voxel_down_sample`), in first-occurrence order.
pub fn voxel_downsample(cloud: &ColoredCloud, voxel_size_m: f32) -> ColoredCloud {
    VoxelGrid::from_cloud(cloud, voxel_size_m).into_cloud()
}

/// A nearest-neighbour index over one cloud (kiddo kd-tree or brute force).
pub enum PointIndex {
    /// kiddo immutable kd-tree over the points.
    Tree(ImmutableKdTree<f32, 3>),
    /// Exhaustive search over a copy of the points (the paper's `faiss.IndexFlatL2`).
    Brute(Vec<[f32; 3]>),
    /// No points: nothing is ever near.
    Empty,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Tree(t) => write!(f, "PointIndex::Tree({} points)", t.size()),
            Self::Brute(p) => write!(f, "PointIndex::Brute({} points)", p.len()),
            Self::Empty => write!(f, "PointIndex::Empty"),
        }
    }
}

impl PointIndex {
    /// Builds an index of `points` with `backend` (a kd-tree for `VoxelHash`, whose hash lives in
    /// [`VoxelGrid`]).
    pub fn build(points: &[[f32; 3]], backend: NnBackend) -> Self {
        if points.is_empty() {
            return Self::Empty;
        }
        match backend {
            NnBackend::BruteForce => Self::Brute(points.to_vec()),
            NnBackend::KdTree | NnBackend::VoxelHash => match ImmutableKdTree::new_from_slice(points) {
                Ok(t) => Self::Tree(t),
                Err(e) => {
                    tracing::warn!(error = ?e, "kd-tree construction failed; falling back to brute force");
                    Self::Brute(points.to_vec())
                }
            },
        }
    }

    /// Squared distance from `q` to its nearest indexed point (infinity when empty).
    pub fn nearest_sq_m2(&self, q: &[f32; 3]) -> f32 {
        match self {
            Self::Tree(t) => t.query(q).nearest_one::<SquaredEuclidean<f32>>().execute().distance,
            Self::Brute(pts) => pts.iter().map(|p| dist_sq(p, q)).fold(f32::INFINITY, f32::min),
            Self::Empty => f32::INFINITY,
        }
    }

    /// Indices of the indexed points within `radius_m` of `q` (inclusive), unsorted.
    pub fn within(&self, q: &[f32; 3], radius_m: f32, out: &mut Vec<usize>) {
        out.clear();
        let r2 = radius_m * radius_m;
        match self {
            Self::Tree(t) => {
                t.query(q).within::<SquaredEuclidean<f32>>(r2).unsorted().visit(|n| out.push(n.item as usize))
            }
            Self::Brute(pts) => out.extend(pts.iter().enumerate().filter(|(_, p)| dist_sq(p, q) <= r2).map(|(i, _)| i)),
            Self::Empty => {}
        }
    }
}

/// Squared Euclidean distance, m².
pub fn dist_sq(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Volumetric overlap nnratio(p_i, p_j): the share of `points_i` that have a neighbour of the
/// indexed cloud `index_j` within `delta_nn_m` (0 when `points_i` is empty).
pub fn nnratio(points_i: &[[f32; 3]], index_j: &PointIndex, delta_nn_m: f32) -> f32 {
    if points_i.is_empty() {
        return 0.0;
    }
    let r2 = delta_nn_m * delta_nn_m;
    let near = points_i.iter().filter(|p| index_j.nearest_sq_m2(p) <= r2).count();
    near as f32 / points_i.len() as f32
}

/// Fixed-radius neighbour search over a static cloud: points sorted by cubic cell (one sort),
/// each cell knowing the index ranges of its 27 neighbour cells, so a query from one of the
/// cloud's own points needs no hashing at all. Cells are keyed x, then y, then z, so the three
/// cells `(x', y', z-1..=z+1)` of one neighbour column are adjacent in the sorted order: a query
/// scans at most 9 contiguous ranges. For radii up to the cell size this beats a kd-tree on dense
/// voxelised clouds (no tree descent, cache-friendly scans).
#[derive(Debug)]
pub struct CellGrid {
    inv: f32,
    /// Points sorted by cell, with their original index.
    sorted: Vec<([f32; 3], u32)>,
    /// Cell of each original point.
    cell_of: Vec<u32>,
    /// Position of each original point in `sorted`.
    slot_of: Vec<u32>,
    /// Per cell: range into `ranges` of its neighbour columns' `(start, end)` in `sorted`.
    range_spans: Vec<(u32, u32)>,
    ranges: Vec<(u32, u32)>,
    /// Per cell: range into `neighbours` of its existing neighbour cells (itself included).
    neighbour_spans: Vec<(u32, u32)>,
    neighbours: Vec<u32>,
    /// Occupied cells' keys, ascending.
    cell_keys: Vec<u64>,
    /// Per cell: `(start, len)` in `sorted`.
    runs: Vec<(u32, u32)>,
}

impl CellGrid {
    /// Buckets `points` into cells of `cell_m`.
    pub fn new(points: &[[f32; 3]], cell_m: f32) -> Self {
        let inv = 1.0 / cell_m;
        // Cells numbered as first seen (a small hash map), then ranked by key; points placed by a
        // counting sort in index order: the order of sorting (key, index) pairs, in O(n).
        let mut ids: VoxelMap<u32> = VoxelMap::default();
        ids.reserve(points.len() / 4 + 1);
        let mut first_keys: Vec<(u64, [i64; 3])> = Vec::new();
        let mut id_of = Vec::with_capacity(points.len());
        for p in points {
            let c = voxel_coords(p, inv);
            let key = pack_voxel(c);
            let next = first_keys.len() as u32;
            let id = *ids.entry(key).or_insert(next);
            if id == next {
                first_keys.push((key, c));
            }
            id_of.push(id);
        }
        let n_cells = first_keys.len();
        let mut order: Vec<u32> = (0..n_cells as u32).collect();
        order.sort_unstable_by_key(|&c| first_keys[c as usize].0);
        let mut rank = vec![0u32; n_cells];
        for (r, &c) in order.iter().enumerate() {
            rank[c as usize] = r as u32;
        }
        let cell_keys: Vec<u64> = order.iter().map(|&c| first_keys[c as usize].0).collect();
        let cell_coords: Vec<[i64; 3]> = order.iter().map(|&c| first_keys[c as usize].1).collect();
        let mut counts = vec![0u32; n_cells];
        let cell_of: Vec<u32> = id_of.iter().map(|&id| rank[id as usize]).collect();
        for &c in &cell_of {
            counts[c as usize] += 1;
        }
        let mut runs: Vec<(u32, u32)> = Vec::with_capacity(n_cells);
        let mut next_slot: Vec<u32> = Vec::with_capacity(n_cells);
        let mut acc = 0u32;
        for &n in &counts {
            runs.push((acc, n));
            next_slot.push(acc);
            acc += n;
        }
        let mut sorted: Vec<([f32; 3], u32)> = vec![([0.0; 3], 0); points.len()];
        let mut slot_of = vec![0u32; points.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            let slot = next_slot[c as usize];
            next_slot[c as usize] += 1;
            sorted[slot as usize] = (points[i], i as u32);
            slot_of[i] = slot;
        }
        // The cells (x+dx, y+dy, z-1..=z+1) of each neighbour column (dx, dy) of every cell, by
        // one merge-like sweep with a cursor per column: the cells are sorted by key, and so are
        // their columns' keys (packing is linear away from the clamped edges; a cursor that
        // would move back restarts with a binary search).
        const COLUMNS: [(i64, i64); 9] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 0), (0, 1), (1, -1), (1, 0), (1, 1)];
        let mut cursor = [0usize; 9];
        let mut range_spans = Vec::with_capacity(n_cells);
        let mut ranges = Vec::with_capacity(n_cells * 6);
        let mut neighbour_spans = Vec::with_capacity(n_cells);
        let mut neighbours = Vec::with_capacity(n_cells * 12);
        for xyz in &cell_coords {
            let (first_range, first_neighbour) = (ranges.len() as u32, neighbours.len() as u32);
            for (col, &(dx, dy)) in COLUMNS.iter().enumerate() {
                let lo = pack_voxel([xyz[0] + dx, xyz[1] + dy, xyz[2] - 1]);
                let hi = pack_voxel([xyz[0] + dx, xyz[1] + dy, xyz[2] + 1]);
                let mut j = cursor[col];
                if j > 0 && cell_keys[j - 1] >= lo {
                    j = cell_keys.partition_point(|&k| k < lo);
                }
                while j < n_cells && cell_keys[j] < lo {
                    j += 1;
                }
                cursor[col] = j;
                let mut k = j;
                while k < n_cells && cell_keys[k] <= hi {
                    neighbours.push(k as u32);
                    k += 1;
                }
                if k > j {
                    let (s0, _) = runs[j];
                    let (s1, n1) = runs[k - 1];
                    ranges.push((s0, s1 + n1));
                }
            }
            range_spans.push((first_range, ranges.len() as u32 - first_range));
            neighbour_spans.push((first_neighbour, neighbours.len() as u32 - first_neighbour));
        }
        Self { inv, sorted, cell_of, slot_of, range_spans, ranges, neighbour_spans, neighbours, cell_keys, runs }
    }

    /// The cell with `key`, if occupied (binary search).
    fn cell_with_key(&self, key: u64) -> Option<usize> {
        self.cell_keys.binary_search(&key).ok()
    }

    /// Number of occupied cells.
    pub fn num_cells(&self) -> usize {
        self.runs.len()
    }

    /// The cell of point `i` of the cloud.
    pub fn cell_of(&self, i: usize) -> Option<usize> {
        self.cell_of.get(i).map(|&c| c as usize)
    }

    /// The occupied cells next to `cell` (itself included).
    pub fn neighbour_cells(&self, cell: usize) -> &[u32] {
        let (first, n) = self.neighbour_spans[cell];
        &self.neighbours[first as usize..(first + n) as usize]
    }

    /// Points in `cell`.
    pub fn cell_len(&self, cell: usize) -> usize {
        self.runs[cell].1 as usize
    }

    /// Indices of the points within `radius_m` (at most the cell size) of point `i` of the
    /// cloud, itself included.
    pub fn within_point(&self, i: usize, radius_m: f32, out: &mut Vec<usize>) {
        out.clear();
        let (Some(&cell), Some(&slot)) = (self.cell_of.get(i), self.slot_of.get(i)) else {
            return;
        };
        let q = self.sorted[slot as usize].0;
        let r2 = radius_m * radius_m;
        let (first, n) = self.range_spans[cell as usize];
        for &(start, end) in &self.ranges[first as usize..(first + n) as usize] {
            for (p, j) in &self.sorted[start as usize..end as usize] {
                if dist_sq(p, &q) <= r2 {
                    out.push(*j as usize);
                }
            }
        }
    }

    /// Indices of the points within `radius_m` of any query `q` (`radius_m` may exceed the cell).
    pub fn within(&self, q: &[f32; 3], radius_m: f32, out: &mut Vec<usize>) {
        out.clear();
        let r2 = radius_m * radius_m;
        let c = voxel_coords(q, self.inv);
        let r = ((radius_m * self.inv) - 1e-4).ceil().max(1.0) as i64;
        for dx in -r..=r {
            for dy in -r..=r {
                for dz in -r..=r {
                    if let Some(k) = self.cell_with_key(pack_voxel([c[0] + dx, c[1] + dy, c[2] + dz])) {
                        let (start, len) = self.runs[k];
                        for (p, j) in &self.sorted[start as usize..(start + len) as usize] {
                            if dist_sq(p, q) <= r2 {
                                out.push(*j as usize);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// DBSCAN over `points` returning the indices of the largest cluster (ties: the one found
/// first), empty when no point is a core point. Neighbours come from a [`CellGrid`] for
/// `NnBackend::VoxelHash` and from a kiddo kd-tree otherwise (the paper's Open3D DBSCAN uses
/// a kd-tree too); both give the same clusters.
pub fn dbscan_largest_cluster(points: &[[f32; 3]], eps_m: f32, min_points: usize) -> Vec<usize> {
    dbscan_largest_cluster_with(points, eps_m, min_points, NnBackend::VoxelHash)
}

/// [`dbscan_largest_cluster`] with an explicit neighbour backend.
///
/// With the cell grid, a point taken from the expansion stack is not queried at all when every
/// point of its 27 neighbour cells already belongs to a cluster: the query could claim nothing
/// (the clusters are exactly those of the plain algorithm). On dense surfaces most points are
/// such interior points once their surroundings are claimed.
pub fn dbscan_largest_cluster_with(
    points: &[[f32; 3]],
    eps_m: f32,
    min_points: usize,
    backend: NnBackend,
) -> Vec<usize> {
    const UNVISITED: u32 = u32::MAX;
    const NOISE: u32 = u32::MAX - 1;
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    enum Neighbours {
        Grid(CellGrid),
        Tree(PointIndex),
    }
    let index = match backend {
        NnBackend::VoxelHash => Neighbours::Grid(CellGrid::new(points, eps_m)),
        _ => Neighbours::Tree(PointIndex::build(points, NnBackend::KdTree)),
    };
    let within = |i: usize, out: &mut Vec<usize>| match &index {
        Neighbours::Grid(g) => g.within_point(i, eps_m, out),
        Neighbours::Tree(t) => t.within(&points[i], eps_m, out),
    };
    // Per cell: points not yet in a cluster (unvisited or noise); grid backend only.
    let mut unclaimed: Vec<u32> = match &index {
        Neighbours::Grid(g) => (0..g.num_cells()).map(|c| g.cell_len(c) as u32).collect(),
        Neighbours::Tree(_) => Vec::new(),
    };
    let cell_of = |i: usize| match &index {
        Neighbours::Grid(g) => g.cell_of(i),
        Neighbours::Tree(_) => None,
    };
    let all_claimed_around = |i: usize, unclaimed: &[u32]| match (&index, cell_of(i)) {
        (Neighbours::Grid(g), Some(c)) => g.neighbour_cells(c).iter().all(|&k| unclaimed[k as usize] == 0),
        _ => false,
    };
    let mut label = vec![UNVISITED; n];
    let mut sizes: Vec<usize> = Vec::new();
    let mut neigh = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    for start in 0..n {
        if label[start] != UNVISITED {
            continue;
        }
        within(start, &mut neigh);
        if neigh.len() < min_points {
            label[start] = NOISE;
            continue;
        }
        let cluster = sizes.len() as u32;
        sizes.push(0);
        // Every point is claimed when first reached, so it is queued at most once.
        let claim = |r: usize, label: &mut [u32], unclaimed: &mut [u32], stack: &mut Vec<usize>| {
            match label[r] {
                UNVISITED => stack.push(r),
                NOISE => {} // border point: joins, does not expand
                _ => return,
            }
            label[r] = cluster;
            if let Some(c) = cell_of(r) {
                unclaimed[c] -= 1;
            }
        };
        // The start point itself: claimed, not queued (its neighbours are known).
        if let Some(c) = cell_of(start) {
            unclaimed[c] -= 1;
        }
        label[start] = cluster;
        for &r in &neigh {
            claim(r, &mut label, &mut unclaimed, &mut stack);
        }
        while let Some(q) = stack.pop() {
            if all_claimed_around(q, &unclaimed) {
                continue;
            }
            within(q, &mut neigh);
            if neigh.len() >= min_points {
                for &r in &neigh {
                    claim(r, &mut label, &mut unclaimed, &mut stack);
                }
            }
        }
    }
    for &l in &label {
        if (l as usize) < sizes.len() {
            sizes[l as usize] += 1;
        }
    }
    let Some((best, _)) = sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))) else {
        return Vec::new();
    };
    (0..n).filter(|&i| label[i] == best as u32).collect()
}

/// Axis-aligned box of the points (all zero when empty).
pub fn aabb_of(points: &[[f32; 3]]) -> Aabb3 {
    if points.is_empty() {
        return Aabb3::default();
    }
    let mut min_m = [f32::INFINITY; 3];
    let mut max_m = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            min_m[k] = min_m[k].min(p[k]);
            max_m[k] = max_m[k].max(p[k]);
        }
    }
    Aabb3 { min_m, max_m }
}

/// The parry3d AABB of an [`Aabb3`], for overlap tests.
pub fn to_parry(a: &Aabb3) -> parry3d::bounding_volume::Aabb {
    parry3d::bounding_volume::Aabb::new(
        parry3d::math::Vector::new(a.min_m[0], a.min_m[1], a.min_m[2]),
        parry3d::math::Vector::new(a.max_m[0], a.max_m[1], a.max_m[2]),
    )
}

/// True when the two boxes, each grown by `margin_m`, intersect (parry3d).
pub fn aabbs_overlap(a: &Aabb3, b: &Aabb3, margin_m: f32) -> bool {
    use parry3d::bounding_volume::BoundingVolume;
    to_parry(a).loosened(margin_m).intersects(&to_parry(b).loosened(margin_m))
}

/// Mean of the points (zero when empty).
pub fn centroid_of(points: &[[f32; 3]]) -> [f32; 3] {
    if points.is_empty() {
        return [0.0; 3];
    }
    let mut s = [0f64; 3];
    for p in points {
        for k in 0..3 {
            s[k] += p[k] as f64;
        }
    }
    s.map(|v| (v / points.len() as f64) as f32)
}

fn cross2(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull of 2D points (Andrew's monotone chain), counter-clockwise, no repeated end.
pub fn convex_hull_2d(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross2(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Gravity-aligned oriented box: yaw from the minimum-area rectangle of the xy footprint's convex
/// hull (rotating calipers), z extent from the points. Yaw is in `[0, π/2)`.
pub fn gravity_obb_of(points: &[[f32; 3]]) -> Obb3 {
    if points.is_empty() {
        return Obb3::default();
    }
    let aabb = aabb_of(points);
    let xy: Vec<[f64; 2]> = points.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
    let hull = convex_hull_2d(&xy);
    let z_c = 0.5 * (aabb.min_m[2] + aabb.max_m[2]);
    let z_h = 0.5 * (aabb.max_m[2] - aabb.min_m[2]);
    // (area, yaw, centre x, centre y, half x, half y)
    let mut best: Option<(f64, f64, f64, f64, f64, f64)> = None;
    if hull.len() >= 3 {
        for i in 0..hull.len() {
            let a = hull[i];
            let b = hull[(i + 1) % hull.len()];
            let yaw = (b[1] - a[1]).atan2(b[0] - a[0]).rem_euclid(std::f64::consts::FRAC_PI_2);
            let (s, c) = yaw.sin_cos();
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for q in &hull {
                let l = [c * q[0] + s * q[1], -s * q[0] + c * q[1]];
                for k in 0..2 {
                    lo[k] = lo[k].min(l[k]);
                    hi[k] = hi[k].max(l[k]);
                }
            }
            let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
            if best.is_none_or(|b| area < b.0 - 1e-12) {
                let (mx, my) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
                best =
                    Some((area, yaw, c * mx - s * my, s * mx + c * my, 0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])));
            }
        }
    }
    match best {
        Some((_, yaw, cx, cy, hx, hy)) => Obb3 {
            center_m: [cx as f32, cy as f32, z_c],
            half_extents_m: [hx as f32, hy as f32, z_h],
            yaw_rad: yaw as f32,
        },
        None => Obb3 { center_m: aabb.center_m(), half_extents_m: aabb.size_m().map(|s| 0.5 * s), yaw_rad: 0.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn intr() -> Intrinsics {
        Intrinsics { width: 640, height: 480, fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 }
    }

    #[test]
    fn backprojects_known_pixel_to_known_world_point() {
        let intr = intr();
        let (w, h) = (640usize, 480usize);
        let mut depth = vec![0.0f32; w * h];
        let mut color = vec![0u8; w * h * 3];
        // Pixel (420, 140) at 2 m: camera point ((420-320)*2/500, (140-240)*2/500, 2) = (0.4, -0.4, 2).
        let idx = 140 * w + 420;
        depth[idx] = 2.0;
        color[3 * idx..3 * idx + 3].copy_from_slice(&[10, 20, 30]);
        // Invalid neighbours: NaN, out of range, zero.
        depth[idx + 1] = f32::NAN;
        depth[idx + 2] = 9.0;
        depth[idx + 3] = 0.05;
        // Camera 1 m up, looking along world +x (optical z -> world x, optical x -> world -y, optical y -> world -z).
        let rot = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let q = UnitQuaternion::from_matrix(&rot);
        let world_from_camera = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), q);
        let cloud = backproject_pixels(
            [idx, idx + 1, idx + 2, idx + 3, idx + 4].into_iter(),
            &intr,
            &depth,
            &color,
            &world_from_camera,
            0.1,
            6.0,
        );
        assert_eq!(cloud.len(), 1);
        let p = Vector3::from(cloud.points_m[0].map(|v| v as f64));
        assert!((p - Vector3::new(2.0, -0.4, 1.4)).norm() < 1e-5, "{p}");
        assert_eq!(cloud.colors_rgb8[0], [10, 20, 30]);
        // Out-of-image indices are skipped, not a panic.
        let none = backproject_pixels([w * h + 5].into_iter(), &intr, &depth, &color, &world_from_camera, 0.1, 6.0);
        assert!(none.is_empty());
    }

    #[test]
    fn voxel_downsample_averages_per_voxel() {
        let cloud = ColoredCloud {
            points_m: vec![[0.01, 0.01, 0.01], [0.02, 0.02, 0.02], [0.11, 0.0, 0.0], [-0.01, 0.0, 0.0]],
            colors_rgb8: vec![[0, 0, 0], [100, 100, 100], [7, 7, 7], [1, 2, 3]],
        };
        let d = voxel_downsample(&cloud, 0.05);
        assert_eq!(d.len(), 3);
        let i = d.points_m.iter().position(|p| (p[0] - 0.015).abs() < 1e-6).unwrap();
        assert_eq!(d.colors_rgb8[i], [50, 50, 50]);
        // Downsampling twice is a no-op on counts.
        assert_eq!(voxel_downsample(&d, 0.05).len(), 3);
    }

    fn grid(origin: [f32; 3], n: usize, step: f32) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                v.push([origin[0] + i as f32 * step, origin[1] + j as f32 * step, origin[2]]);
            }
        }
        v
    }

    #[test]
    fn dbscan_keeps_largest_cluster_and_drops_noise() {
        let mut pts = grid([0.0; 3], 10, 0.025); // 100 points
        pts.extend(grid([1.0, 0.0, 0.0], 6, 0.025)); // 36 points, separate
        pts.push([5.0, 5.0, 5.0]); // noise
        let keep = dbscan_largest_cluster(&pts, 0.075, 10);
        assert_eq!(keep.len(), 100);
        assert_eq!(dbscan_largest_cluster_with(&pts, 0.075, 10, NnBackend::KdTree), keep);
        // The cell grid answers radius queries exactly as the kd-tree does.
        let (grid, tree) = (CellGrid::new(&pts, 0.075), PointIndex::build(&pts, NnBackend::KdTree));
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        for i in (0..pts.len()).step_by(7) {
            grid.within_point(i, 0.06, &mut a);
            grid.within(&pts[i], 0.06, &mut b);
            tree.within(&pts[i], 0.06, &mut c);
            for v in [&mut a, &mut b, &mut c] {
                v.sort_unstable();
            }
            assert_eq!((&a, &b), (&c, &c), "point {i}");
        }
        assert!(keep.iter().all(|&i| i < 100));
        assert!(dbscan_largest_cluster(&pts[100..101], 0.075, 10).is_empty());
    }

    #[test]
    fn nnratio_counts_share_with_neighbour_both_backends() {
        let a = grid([0.0; 3], 10, 0.025);
        let mut b = grid([0.125, 0.0, 0.0], 10, 0.025); // overlaps a's columns 5..9 -> 50%
        b.push([9.0, 9.0, 9.0]);
        for backend in [NnBackend::KdTree, NnBackend::BruteForce] {
            let ib = PointIndex::build(&b, backend);
            let r = nnratio(&a, &ib, 0.01);
            assert!((r - 0.5).abs() < 1e-6, "{backend:?} {r}");
            let ia = PointIndex::build(&a, backend);
            assert!((nnratio(&b, &ia, 0.01) - 50.0 / 101.0).abs() < 1e-6);
        }
        assert_eq!(nnratio(&a, &PointIndex::build(&[], NnBackend::KdTree), 1.0), 0.0);
        // The voxel hash gives the same ratios (points are voxel centres of 2.5 cm voxels).
        let cloud = |pts: &[[f32; 3]]| ColoredCloud { points_m: pts.to_vec(), colors_rgb8: vec![[0; 3]; pts.len()] };
        let shift =
            |pts: &[[f32; 3]]| pts.iter().map(|p| [p[0] + 0.0125, p[1] + 0.0125, p[2] + 0.0125]).collect::<Vec<_>>();
        let (a, b) = (shift(&a), shift(&b));
        let gb = VoxelGrid::from_cloud(&cloud(&b), 0.025);
        assert!((gb.nnratio_of(&a, 0.01) - 0.5).abs() < 1e-6);
        assert!((gb.nnratio_of(&a, 0.02) - 0.5).abs() < 1e-6, "{}", gb.nnratio_of(&a, 0.02));
        let ga = VoxelGrid::from_cloud(&cloud(&a), 0.025);
        assert!((ga.nnratio_of(&b, 0.02) - 50.0 / 101.0).abs() < 1e-6);
        // Radius larger than a voxel: neighbours two cells away are found.
        assert!(ga.has_neighbour(&[a[0][0] - 0.045, a[0][1], a[0][2]], 0.05));
        assert!(!ga.has_neighbour(&[a[0][0] - 0.06, a[0][1], a[0][2]], 0.05));
    }

    /// A deterministic pseudo-random cloud: two noisy surfaces (a floor patch and a curved
    /// wall), a separate small blob, and scattered noise.
    fn irregular_cloud(seed: u64) -> Vec<[f32; 3]> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) as f32) / (1u64 << 31) as f32
        };
        let mut pts = Vec::new();
        for _ in 0..1500 {
            pts.push([rnd() * 0.8, rnd() * 0.6, 0.01 * rnd()]);
        }
        for _ in 0..1200 {
            let a = rnd() * 1.5;
            pts.push([0.9 + 0.3 * a.cos(), 0.3 * a.sin(), rnd() * 0.7]);
        }
        for _ in 0..80 {
            pts.push([2.0 + 0.05 * rnd(), 2.0 + 0.05 * rnd(), 0.05 * rnd()]);
        }
        for _ in 0..60 {
            pts.push([-1.0 + 4.0 * rnd(), -1.0 + 4.0 * rnd(), 2.0 * rnd()]);
        }
        pts
    }

    #[test]
    fn grid_dbscan_and_neighbours_equal_the_kd_tree_on_irregular_clouds() {
        for seed in 1..4 {
            let pts = irregular_cloud(seed);
            for (eps, min_pts) in [(0.075, 10), (0.04, 5), (0.12, 25)] {
                let grid = dbscan_largest_cluster_with(&pts, eps, min_pts, NnBackend::VoxelHash);
                let tree = dbscan_largest_cluster_with(&pts, eps, min_pts, NnBackend::KdTree);
                assert!(!grid.is_empty(), "seed {seed} eps {eps}");
                assert_eq!(grid, tree, "seed {seed} eps {eps} min {min_pts}");
            }
            let cells = CellGrid::new(&pts, 0.075);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for i in (0..pts.len()).step_by(13) {
                cells.within_point(i, 0.075, &mut a);
                a.sort_unstable();
                b.clear();
                b.extend((0..pts.len()).filter(|&j| dist_sq(&pts[i], &pts[j]) <= 0.075 * 0.075));
                assert_eq!(a, b, "seed {seed} point {i}");
            }
        }
    }

    #[test]
    fn voxel_grid_retain_keeps_the_flagged_voxels_and_their_neighbour_test() {
        let cloud = ColoredCloud {
            points_m: vec![[0.01, 0.01, 0.01], [0.51, 0.01, 0.01], [1.01, 0.01, 0.01]],
            colors_rgb8: vec![[1, 2, 3]; 3],
        };
        let mut g = VoxelGrid::from_cloud(&cloud, 0.05);
        assert_eq!(g.retain(&[true, false, true]), 1);
        assert_eq!(g.len(), 2);
        assert_eq!(g.cloud().points_m, vec![[0.01, 0.01, 0.01], [1.01, 0.01, 0.01]]);
        assert!(g.has_neighbour(&[1.0, 0.0, 0.0], 0.05));
        assert!(!g.has_neighbour(&[0.5, 0.0, 0.0], 0.05));
        g.insert(&[0.52, 0.01, 0.01], &[0, 0, 0]);
        assert_eq!(g.len(), 3);
        assert_eq!(g.retain(&[true, true, true]), 0);
    }

    #[test]
    fn voxel_grid_neighbour_test_equals_brute_force() {
        let pts = irregular_cloud(7);
        let cloud = ColoredCloud { points_m: pts.clone(), colors_rgb8: vec![[0; 3]; pts.len()] };
        let g = VoxelGrid::from_cloud(&cloud, 0.025);
        let means = &g.cloud().points_m;
        let queries = irregular_cloud(8);
        for r in [0.01f32, 0.025, 0.04] {
            for q in queries.iter().step_by(3) {
                let brute = means.iter().any(|m| dist_sq(m, q) <= r * r);
                assert_eq!(g.has_neighbour(q, r), brute, "r {r} q {q:?}");
            }
            let brute = queries.iter().filter(|q| means.iter().any(|m| dist_sq(m, q) <= r * r)).count() as f32
                / queries.len() as f32;
            assert!((g.nnratio_of(&queries, r) - brute).abs() < 1e-6, "r {r}");
        }
    }

    #[test]
    fn fast_floor_equals_floor() {
        for x in [
            -2.5f32,
            -2.0,
            -1e-7,
            -0.0,
            0.0,
            1e-7,
            0.999_999_9,
            1.0,
            3.5,
            1e10,
            -1e10,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn gravity_obb_recovers_yawed_rectangle() {
        let yaw = 0.4f32;
        let (s, c) = yaw.sin_cos();
        let mut pts = Vec::new();
        for i in 0..=40 {
            for j in 0..=20 {
                for z in [0.0f32, 0.5] {
                    let (lx, ly) = (i as f32 * 0.025 - 0.5, j as f32 * 0.025 - 0.25);
                    pts.push([2.0 + c * lx - s * ly, 1.0 + s * lx + c * ly, z]);
                }
            }
        }
        let obb = gravity_obb_of(&pts);
        assert!((obb.yaw_rad - yaw).abs() < 1e-3, "{obb:?}");
        assert!((obb.half_extents_m[0] - 0.5).abs() < 1e-3 && (obb.half_extents_m[1] - 0.25).abs() < 1e-3);
        assert!((obb.center_m[0] - 2.0).abs() < 1e-3 && (obb.center_m[2] - 0.25).abs() < 1e-6);
        let aabb = aabb_of(&pts);
        assert!(aabbs_overlap(&aabb, &Aabb3 { min_m: [2.0, 1.0, 0.0], max_m: [2.1, 1.1, 0.1] }, 0.0));
        assert!(!aabbs_overlap(&aabb, &Aabb3 { min_m: [9.0; 3], max_m: [9.5; 3] }, 0.1));
    }
}

/// Cells of a 2D grid crossed by the segment `a`..`b` (map frame, m), in order, for a grid of
/// `1 / inv_cell_m` metre cells with cell `(0, 0)` at the origin (Amanatides–Woo traversal).
/// `visit` gets integer cell coordinates; at most `max_cells` are visited.
pub fn for_cells_on_segment(
    a: [f64; 2],
    b: [f64; 2],
    inv_cell_m: f64,
    max_cells: usize,
    mut visit: impl FnMut(i64, i64),
) {
    let (ax, ay, bx, by) = (a[0] * inv_cell_m, a[1] * inv_cell_m, b[0] * inv_cell_m, b[1] * inv_cell_m);
    if ![ax, ay, bx, by].iter().all(|v| v.is_finite() && v.abs() < 1e15) {
        return;
    }
    let (mut cx, mut cy) = (ax.floor() as i64, ay.floor() as i64);
    let (ex, ey) = (bx.floor() as i64, by.floor() as i64);
    let (dx, dy) = (bx - ax, by - ay);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    // Parameter t (0..1 along the segment) of the next vertical / horizontal cell boundary.
    let next = |p: f64, d: f64, c: i64| {
        if d > 0.0 {
            (c as f64 + 1.0 - p) / d
        } else if d < 0.0 {
            (c as f64 - p) / d
        } else {
            f64::INFINITY
        }
    };
    let (mut t_x, mut t_y) = (next(ax, dx, cx), next(ay, dy, cy));
    let step_t = |d: f64| if d != 0.0 { 1.0 / d.abs() } else { f64::INFINITY };
    let (dt_x, dt_y) = (step_t(dx), step_t(dy));
    for _ in 0..max_cells {
        visit(cx, cy);
        if cx == ex && cy == ey {
            return;
        }
        if t_x < t_y {
            if t_x > 1.0 {
                return;
            }
            cx += step_x;
            t_x += dt_x;
        } else {
            if t_y > 1.0 {
                return;
            }
            cy += step_y;
            t_y += dt_y;
        }
    }
}

/// Free space observed by depth rays, carved frame by frame into a 2D grid of the map frame
/// (z up): a ray from the camera to a measured surface point proves the space it crosses empty,
/// so every cell it crosses inside the height band `[floor + band_min, floor + band_max]` is
/// counted free for that frame, and the cell where it ends inside the band counts a hit. Each
/// cell counts at most once per frame. The grid grows with the observed area (bounded by
/// `max_extent_m`).
///
/// Cheap by construction: the rays of one frame are binned by azimuth around the camera (bins
/// narrow enough to stay within one cell at the frame's longest range); per bin the union of
/// the rays' in-band ranges is kept as a few disjoint intervals (overlapping ones merge; when
/// more are needed, the shortest is dropped, never bridged: an obstacle between two intervals
/// stays uncarved), so a few segments per bin are traversed instead of one per ray.
#[derive(Debug, Clone)]
pub struct FreeSpaceCarver {
    resolution_m: f64,
    band_min_height_m: f32,
    band_max_height_m: f32,
    max_extent_m: f64,
    /// Integer coordinates of cell `[0, 0]` of the storage.
    origin_cell: [i64; 2],
    width: usize,
    height: usize,
    free: Vec<u16>,
    hit: Vec<u16>,
    /// Frame stamp (1-based) of the last free / hit count per cell: one count per frame.
    free_stamp: Vec<u32>,
    hit_stamp: Vec<u32>,
    stamp: u32,
    /// Per azimuth bin of the current frame: disjoint in-band horizontal ranges from the
    /// camera, m.
    bins: Vec<BinRanges>,
    touched: Vec<u32>,
    floor_z_m: f32,
    frames_carved: usize,
    frames_skipped: usize,
}

/// Storage grows by at least this many cells beyond what a frame needs (fewer reallocations).
const FREE_GROW_MARGIN_CELLS: i64 = 32;

/// Disjoint ranges `[from, to]` (m from the camera) kept per azimuth bin.
const BIN_RANGES: usize = 4;

/// The union of the in-band ranges of the rays of one azimuth bin, as at most [`BIN_RANGES`]
/// disjoint intervals.
#[derive(Debug, Clone, Copy, Default)]
struct BinRanges {
    n: u8,
    r: [(f32, f32); BIN_RANGES],
}

impl BinRanges {
    /// Adds `[a, b]`; intervals closer than `join_m` merge. With no slot left the shortest
    /// interval (the new one included) is dropped: the union shrinks, it never bridges a gap.
    fn add(&mut self, mut a: f32, mut b: f32, join_m: f32) {
        let mut k = 0;
        while k < self.n as usize {
            let (c, d) = self.r[k];
            if a <= d + join_m && c <= b + join_m {
                (a, b) = (a.min(c), b.max(d));
                self.n -= 1;
                self.r[k] = self.r[self.n as usize];
            } else {
                k += 1;
            }
        }
        if (self.n as usize) < BIN_RANGES {
            self.r[self.n as usize] = (a, b);
            self.n += 1;
            return;
        }
        let lengths = self.r.iter().map(|(c, d)| d - c).enumerate();
        let (shortest, len) = lengths.fold((0, f32::INFINITY), |m, x| if x.1 < m.1 { x } else { m });
        if b - a > len {
            self.r[shortest] = (a, b);
        }
    }
}

impl FreeSpaceCarver {
    /// An empty carver with `resolution_m` cells and the band `[band_min, band_max]` above the
    /// floor; frames that would grow the grid beyond `max_extent_m` on a side are not carved.
    pub fn new(resolution_m: f32, band_min_height_m: f32, band_max_height_m: f32, max_extent_m: f32) -> Self {
        Self {
            resolution_m: f64::from(resolution_m),
            band_min_height_m,
            band_max_height_m,
            max_extent_m: f64::from(max_extent_m),
            origin_cell: [0, 0],
            width: 0,
            height: 0,
            free: Vec::new(),
            hit: Vec::new(),
            free_stamp: Vec::new(),
            hit_stamp: Vec::new(),
            stamp: 0,
            bins: Vec::new(),
            touched: Vec::new(),
            floor_z_m: f32::NAN,
            frames_carved: 0,
            frames_skipped: 0,
        }
    }

    /// Frames carved so far.
    pub fn frames_carved(&self) -> usize {
        self.frames_carved
    }

    /// Frames not carved (no floor known yet, non-finite pose, or beyond `max_extent_m`).
    pub fn frames_skipped(&self) -> usize {
        self.frames_skipped
    }

    /// Carves one frame: `camera_m` is the camera position, `points_m` the frame's measured
    /// surface points (map frame), `floor_z_m` the floor height in use (`None`: not carved).
    pub fn carve(&mut self, camera_m: [f64; 3], points_m: &[[f32; 3]], floor_z_m: Option<f32>) {
        let Some(floor_z_m) = floor_z_m.filter(|z| z.is_finite()) else {
            self.frames_skipped += 1;
            return;
        };
        if !camera_m.iter().all(|v| v.is_finite()) || points_m.is_empty() {
            self.frames_skipped += 1;
            return;
        }
        let inv = 1.0 / self.resolution_m;
        let (lo, hi) = (floor_z_m + self.band_min_height_m, floor_z_m + self.band_max_height_m);
        let (cx, cy, cz) = (camera_m[0], camera_m[1], camera_m[2] as f32);
        // The frame's horizontal reach and bounds.
        let (mut min_xy, mut max_xy, mut range_m) = ([cx, cy], [cx, cy], 0.0f64);
        for p in points_m {
            let (x, y) = (f64::from(p[0]), f64::from(p[1]));
            if !(x.is_finite() && y.is_finite() && p[2].is_finite()) {
                continue;
            }
            min_xy = [min_xy[0].min(x), min_xy[1].min(y)];
            max_xy = [max_xy[0].max(x), max_xy[1].max(y)];
            range_m = range_m.max((x - cx).abs() + (y - cy).abs());
        }
        let cell = |v: f64| (v * inv).floor() as i64;
        let (lo_cell, hi_cell) = ([cell(min_xy[0]), cell(min_xy[1])], [cell(max_xy[0]), cell(max_xy[1])]);
        if !self.ensure(lo_cell, hi_cell) {
            self.frames_skipped += 1;
            return;
        }
        self.stamp = self.stamp.wrapping_add(1).max(1);
        self.floor_z_m = floor_z_m;
        // Diamond-angle bins (no atan2): 4 units around the circle, a bin at most twice as wide
        // in angle as in diamond units; sized so a bin is within a cell at the frame's range.
        let n_bins = ((8.0 * range_m * inv).ceil() as usize).clamp(8, 1 << 15);
        self.bins.clear();
        self.bins.resize(n_bins, BinRanges::default());
        self.touched.clear();
        let join_m = 0.5 * self.resolution_m as f32;
        let bins_per_unit = n_bins as f32 / 4.0;
        for p in points_m {
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let (dx, dy, dz) = ((f64::from(p[0]) - cx) as f32, (f64::from(p[1]) - cy) as f32, p[2] - cz);
            if p[2] >= lo && p[2] <= hi {
                self.mark_hit(cell(f64::from(p[0])), cell(f64::from(p[1])));
            }
            // Part of the ray (s in 0..1 from camera to point) inside the band.
            let (s0, s1) = if dz.abs() < 1e-6 {
                if cz >= lo && cz <= hi {
                    (0.0, 1.0)
                } else {
                    continue;
                }
            } else {
                let (a, b) = ((lo - cz) / dz, (hi - cz) / dz);
                (a.min(b).max(0.0), a.max(b).min(1.0))
            };
            if s0 >= s1 {
                continue;
            }
            let d = (dx * dx + dy * dy).sqrt();
            if d < 1e-6 {
                continue;
            }
            let bin = ((diamond_angle(dx, dy) * bins_per_unit) as usize).min(n_bins - 1);
            let b = &mut self.bins[bin];
            if b.n == 0 {
                self.touched.push(bin as u32);
            }
            b.add(s0 * d, s1 * d, join_m);
        }
        let touched = std::mem::take(&mut self.touched);
        for &bin in &touched {
            let ranges = self.bins[bin as usize];
            let dir = diamond_direction((bin as f32 + 0.5) / bins_per_unit);
            for &(r0, r1) in &ranges.r[..ranges.n as usize] {
                let (r0, r1) = (f64::from(r0), f64::from(r1));
                let a = [cx + dir[0] * r0, cy + dir[1] * r0];
                let b = [cx + dir[0] * r1, cy + dir[1] * r1];
                let max_cells = (4.0 * ((r1 - r0) * inv + 2.0)) as usize;
                let (ox, oy, stamp) = (self.origin_cell[0], self.origin_cell[1], self.stamp);
                let (w, h) = (self.width as i64, self.height as i64);
                let (free, free_stamp) = (&mut self.free, &mut self.free_stamp);
                for_cells_on_segment(a, b, inv, max_cells, |x, y| {
                    let (c, r) = (x - ox, y - oy);
                    if c >= 0 && r >= 0 && c < w && r < h {
                        let i = (r * w + c) as usize;
                        if free_stamp[i] != stamp {
                            free_stamp[i] = stamp;
                            free[i] = free[i].saturating_add(1);
                        }
                    }
                });
            }
        }
        self.touched = touched;
        self.frames_carved += 1;
    }

    fn mark_hit(&mut self, x: i64, y: i64) {
        let (c, r) = (x - self.origin_cell[0], y - self.origin_cell[1]);
        if c >= 0 && r >= 0 && (c as usize) < self.width && (r as usize) < self.height {
            let i = r as usize * self.width + c as usize;
            if self.hit_stamp[i] != self.stamp {
                self.hit_stamp[i] = self.stamp;
                self.hit[i] = self.hit[i].saturating_add(1);
            }
        }
    }

    /// Grows the storage to hold cells `lo..=hi`; false (nothing changed) when that would make a
    /// side longer than `max_extent_m`.
    fn ensure(&mut self, lo: [i64; 2], hi: [i64; 2]) -> bool {
        let max_cells = (self.max_extent_m / self.resolution_m).ceil() as i64;
        let (cur_lo, cur_hi) = if self.width == 0 {
            (lo, hi)
        } else {
            let o = self.origin_cell;
            (o, [o[0] + self.width as i64 - 1, o[1] + self.height as i64 - 1])
        };
        let need_lo = [lo[0].min(cur_lo[0]), lo[1].min(cur_lo[1])];
        let need_hi = [hi[0].max(cur_hi[0]), hi[1].max(cur_hi[1])];
        if (0..2).any(|k| need_hi[k] - need_lo[k] + 1 > max_cells) {
            return false;
        }
        if self.width > 0 && need_lo == cur_lo && need_hi == cur_hi {
            return true;
        }
        // Grow with a margin, the whole never beyond max_extent_m.
        let mut new_lo = [0i64; 2];
        let mut new_hi = [0i64; 2];
        for k in 0..2 {
            let slack = (max_cells - (need_hi[k] - need_lo[k] + 1)).max(0);
            let margin = FREE_GROW_MARGIN_CELLS.min(slack / 2);
            let grow_lo = if need_lo[k] < cur_lo[k] || self.width == 0 { margin } else { 0 };
            let grow_hi = if need_hi[k] > cur_hi[k] || self.width == 0 { margin } else { 0 };
            new_lo[k] = need_lo[k] - grow_lo;
            new_hi[k] = need_hi[k] + grow_hi;
        }
        let (nw, nh) = ((new_hi[0] - new_lo[0] + 1) as usize, (new_hi[1] - new_lo[1] + 1) as usize);
        let mut free = vec![0u16; nw * nh];
        let mut hit = vec![0u16; nw * nh];
        let mut free_stamp = vec![0u32; nw * nh];
        let mut hit_stamp = vec![0u32; nw * nh];
        if self.width > 0 {
            let (dc, dr) = ((self.origin_cell[0] - new_lo[0]) as usize, (self.origin_cell[1] - new_lo[1]) as usize);
            for r in 0..self.height {
                let (src, dst) = (r * self.width, (r + dr) * nw + dc);
                free[dst..dst + self.width].copy_from_slice(&self.free[src..src + self.width]);
                hit[dst..dst + self.width].copy_from_slice(&self.hit[src..src + self.width]);
                free_stamp[dst..dst + self.width].copy_from_slice(&self.free_stamp[src..src + self.width]);
                hit_stamp[dst..dst + self.width].copy_from_slice(&self.hit_stamp[src..src + self.width]);
            }
        }
        (self.free, self.hit, self.free_stamp, self.hit_stamp) = (free, hit, free_stamp, hit_stamp);
        (self.origin_cell, self.width, self.height) = (new_lo, nw, nh);
        true
    }

    /// The observed cells as the map file's grid, cropped to the cells with a count (`None`
    /// when nothing was carved).
    pub fn to_grid(&self) -> Option<o3dsim_msgs::map::FreeSpaceGrid> {
        let (mut lo, mut hi) = ([usize::MAX; 2], [0usize; 2]);
        for r in 0..self.height {
            for c in 0..self.width {
                let i = r * self.width + c;
                if self.free[i] > 0 || self.hit[i] > 0 {
                    lo = [lo[0].min(c), lo[1].min(r)];
                    hi = [hi[0].max(c), hi[1].max(r)];
                }
            }
        }
        if lo[0] == usize::MAX {
            return None;
        }
        let (w, h) = (hi[0] - lo[0] + 1, hi[1] - lo[1] + 1);
        let mut free_frames = Vec::with_capacity(w * h);
        let mut hit_frames = Vec::with_capacity(w * h);
        for r in lo[1]..=hi[1] {
            let row = r * self.width;
            free_frames.extend_from_slice(&self.free[row + lo[0]..=row + hi[0]]);
            hit_frames.extend_from_slice(&self.hit[row + lo[0]..=row + hi[0]]);
        }
        let res = self.resolution_m;
        Some(o3dsim_msgs::map::FreeSpaceGrid {
            resolution_m: res as f32,
            origin_xy_m: [
                ((self.origin_cell[0] + lo[0] as i64) as f64 * res) as f32,
                ((self.origin_cell[1] + lo[1] as i64) as f64 * res) as f32,
            ],
            width_cells: w as u32,
            height_cells: h as u32,
            floor_z_m: self.floor_z_m,
            band_min_height_m: self.band_min_height_m,
            band_max_height_m: self.band_max_height_m,
            free_frames,
            hit_frames,
        })
    }
}

/// Pseudo-angle of `(x, y)` in `[0, 4)`, monotonic in the true angle counter-clockwise from +x
/// (no trigonometry).
fn diamond_angle(x: f32, y: f32) -> f32 {
    let a = if y >= 0.0 {
        if x >= 0.0 {
            y / (x + y)
        } else {
            1.0 - x / (-x + y)
        }
    } else if x < 0.0 {
        2.0 - y / (-x - y)
    } else {
        3.0 + x / (x - y)
    };
    if a.is_finite() {
        a.clamp(0.0, 3.999_999)
    } else {
        0.0
    }
}

/// Unit direction of a diamond angle (inverse of [`diamond_angle`]).
fn diamond_direction(a: f32) -> [f64; 2] {
    let a = f64::from(a.rem_euclid(4.0));
    let (x, y) = if a < 1.0 {
        (1.0 - a, a)
    } else if a < 2.0 {
        (1.0 - a, 2.0 - a)
    } else if a < 3.0 {
        (a - 3.0, 2.0 - a)
    } else {
        (a - 3.0, a - 4.0)
    };
    let n = x.hypot(y);
    [x / n, y / n]
}

#[cfg(test)]
mod free_space_tests {
    use super::*;

    #[test]
    fn segment_cells_are_contiguous_and_end_at_the_end() {
        let mut cells = Vec::new();
        for_cells_on_segment([0.02, 0.03], [0.47, 0.21], 20.0, 100, |x, y| cells.push((x, y)));
        assert_eq!(cells.first(), Some(&(0, 0)));
        assert_eq!(cells.last(), Some(&(9, 4)));
        for w in cells.windows(2) {
            let (dx, dy) = ((w[1].0 - w[0].0).abs(), (w[1].1 - w[0].1).abs());
            assert_eq!(dx + dy, 1, "4-connected steps only: {cells:?}");
        }
        // 9 steps in x and 4 in y: 14 cells.
        assert_eq!(cells.len(), 14, "{cells:?}");
        let mut back = Vec::new();
        for_cells_on_segment([0.47, 0.21], [0.02, 0.03], 20.0, 100, |x, y| back.push((x, y)));
        assert_eq!(back.first(), Some(&(9, 4)));
        assert_eq!(back.last(), Some(&(0, 0)));
        // Non-finite input visits nothing; the cap is honoured.
        let mut n = 0;
        for_cells_on_segment([f64::NAN, 0.0], [1.0, 1.0], 20.0, 100, |_, _| n += 1);
        assert_eq!(n, 0);
        for_cells_on_segment([0.0, 0.0], [10.0, 0.0], 20.0, 7, |_, _| n += 1);
        assert_eq!(n, 7);
    }

    #[test]
    fn diamond_angle_round_trips() {
        for k in 0..64 {
            let a = k as f64 * std::f64::consts::TAU / 64.0 + 0.01;
            let (x, y) = (a.cos() as f32, a.sin() as f32);
            let d = diamond_direction(diamond_angle(x, y));
            assert!((d[0] - f64::from(x)).abs() < 1e-4 && (d[1] - f64::from(y)).abs() < 1e-4, "{a}: {d:?}");
        }
    }

    /// A camera at (0, 0, 1) m above a floor at z = 0, seeing a wall at x = 2.02 m (0..2 m high)
    /// and the floor in front of it, through rays fanning over +-0.3 rad.
    fn wall_scene() -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        for i in 0..=60 {
            let a = -0.3 + 0.01 * i as f32;
            for k in 0..=20 {
                let z = 0.1 * k as f32;
                pts.push([2.02, 2.02 * a.tan(), z]);
            }
            for k in 1..=15 {
                let r = 0.1 * k as f32;
                pts.push([r * a.cos(), r * a.sin(), 0.0]);
            }
        }
        pts
    }

    #[test]
    fn rays_carve_the_band_up_to_the_wall_and_not_behind_it() {
        let mut carver = FreeSpaceCarver::new(0.05, 0.05, 1.8, 200.0);
        carver.carve([0.0, 0.0, 1.0], &wall_scene(), None);
        assert_eq!((carver.frames_carved(), carver.frames_skipped()), (0, 1), "no floor: not carved");
        assert!(carver.to_grid().is_none());
        carver.carve([0.0, 0.0, 1.0], &wall_scene(), Some(0.0));
        carver.carve([0.0, 0.0, 1.0], &wall_scene(), Some(0.0));
        let g = carver.to_grid().expect("carved");
        assert_eq!(g.floor_z_m, 0.0);
        let at = |x: f64, y: f64| g.cell_of(x, y).map(|c| c[1] as usize * g.width_cells as usize + c[0] as usize);
        let free = |x: f64, y: f64| at(x, y).map_or(0, |i| g.free_frames[i]);
        let hits = |x: f64, y: f64| at(x, y).map_or(0, |i| g.hit_frames[i]);
        // Between the camera and the wall: free in both frames (once per frame).
        for x in [0.1, 0.5, 1.0, 1.5, 1.9] {
            assert_eq!(free(x, 0.02), 2, "x = {x}");
        }
        // The wall's points in the band are hits; nothing behind the wall is free.
        assert_eq!(hits(2.03, 0.02), 2);
        assert_eq!(free(2.2, 0.02), 0);
        assert!(g.cell_of(2.2, 0.02).is_none(), "the grid ends at the last observed cell");
        // Floor points (z = 0, below the band) are no hits; the sides outside the fan not free.
        assert_eq!(hits(1.0, 0.02), 0);
        assert_eq!(free(1.0, 0.9), 0);
    }

    #[test]
    fn bin_ranges_merge_overlaps_and_never_bridge_gaps() {
        let mut b = BinRanges::default();
        b.add(1.0, 2.0, 0.025);
        b.add(1.9, 2.5, 0.025);
        b.add(2.51, 3.0, 0.025);
        assert_eq!(&b.r[..b.n as usize], &[(1.0, 3.0)], "overlapping and touching ranges merge");
        b.add(4.0, 4.5, 0.025);
        b.add(0.1, 0.2, 0.025);
        b.add(5.0, 5.05, 0.025);
        assert_eq!(b.n, 4);
        // A fifth disjoint range: the shortest of all goes; nothing is joined across a gap.
        b.add(6.0, 7.0, 0.025);
        let mut r = b.r[..b.n as usize].to_vec();
        r.sort_by(|x, y| x.0.total_cmp(&y.0));
        assert_eq!(r, vec![(0.1, 0.2), (1.0, 3.0), (4.0, 4.5), (6.0, 7.0)]);
    }

    #[test]
    fn rays_from_above_the_band_do_not_carve_the_obstacle_between() {
        // A camera 1.3 m above the floor, a 0.8 m box at x 2.0..2.5, floor seen before and
        // behind it; the band ends at 0.5 m: floor rays count only near their ends.
        let mut pts = Vec::new();
        for i in 0..=40 {
            let y = -0.2 + 0.01 * i as f32;
            for k in 0..=140 {
                // The box's shadow on the floor ends at 2.5 * 1.3 / (1.3 - 0.8) = 6.5 m.
                let x = 1.0 + 0.05 * k as f32;
                if !(x > 2.0 && x < 6.5) {
                    pts.push([x, y, 0.0]);
                }
            }
            for k in 0..=10 {
                pts.push([2.0 + 0.05 * k as f32, y, 0.8]);
            }
        }
        let mut carver = FreeSpaceCarver::new(0.05, 0.05, 0.5, 200.0);
        carver.carve([0.0, 0.0, 1.3], &pts, Some(0.0));
        let g = carver.to_grid().expect("carved");
        let at = |c: [u32; 2]| c[1] as usize * g.width_cells as usize + c[0] as usize;
        let free = |x: f64| g.cell_of(x, 0.02).map_or(0, |c| g.free_frames[at(c)]);
        assert_eq!(free(1.9), 1, "floor just before the box");
        assert_eq!(free(6.8), 1, "floor behind the box's shadow");
        // Rays to the floor at 6.5 m dip below 0.5 m only after 6.5 * 0.8 / 1.3 = 4 m.
        for x in [2.05, 2.2, 2.45, 3.0, 3.9] {
            assert_eq!(free(x), 0, "x = {x}: under the box top");
        }
        assert_eq!(free(0.5), 0, "under the camera the rays are above the band");
    }

    #[test]
    fn a_frame_beyond_the_extent_is_not_carved() {
        let mut carver = FreeSpaceCarver::new(0.05, 0.05, 1.8, 20.0);
        carver.carve([0.0, 0.0, 1.0], &wall_scene(), Some(0.0));
        let before = carver.to_grid();
        // A bad pose 1 km away: the grid would be 1 km wide.
        let far: Vec<[f32; 3]> = wall_scene().iter().map(|p| [p[0] + 1000.0, p[1], p[2]]).collect();
        carver.carve([1000.0, 0.0, 1.0], &far, Some(0.0));
        assert_eq!((carver.frames_carved(), carver.frames_skipped()), (1, 1));
        assert_eq!(carver.to_grid(), before);
        // A pose next to it that grows the grid keeps every count.
        let near: Vec<[f32; 3]> = wall_scene().iter().map(|p| [p[0] - 3.0, p[1] + 2.0, p[2]]).collect();
        carver.carve([-3.0, 2.0, 1.0], &near, Some(0.0));
        let g = carver.to_grid().expect("carved");
        let i = |x: f64, y: f64| g.cell_of(x, y).map(|c| c[1] as usize * g.width_cells as usize + c[0] as usize);
        assert_eq!(i(1.0, 0.02).map(|i| g.free_frames[i]), Some(1));
        assert_eq!(i(-2.0, 2.02).map(|i| g.free_frames[i]), Some(1));
    }
}
