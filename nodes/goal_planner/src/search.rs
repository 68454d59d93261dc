//! Grid search kernels: connected-component labelling of the traversable mask (once per
//! planner), A* with jump-point pruning between two cells (per query), and the full
//! bucket-queue Dijkstra flood (the reference implementation, see [`crate::reference`]).
//!
//! All searches use the same 8-connected move set with integer step costs 70 (straight) and 99
//! (diagonal), i.e. 1 : 1.4143 ≈ 1 : √2, and forbid diagonal steps that cut an obstacle corner.
//! They run on the padded mask (one non-passable border cell on every side), so neighbour
//! lookups need no bounds checks.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// Cost of a straight step.
pub(crate) const COST_STRAIGHT: u32 = 70;
/// Cost of a diagonal step.
pub(crate) const COST_DIAGONAL: u32 = 99;
/// Parent marker of the start cell (and of unreached cells) in the Dijkstra flood.
pub(crate) const NO_PARENT: u8 = u8::MAX;
/// The 8 moves as (dcol, drow); 0..4 straight, 4..8 diagonal.
pub(crate) const MOVES: [(i32, i32); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

/// Dijkstra buckets: steps cost at most 99 < 100, so a ring of 100 buckets never aliases.
const DIJKSTRA_BUCKETS: usize = 100;

/// Padded-index offsets of the 8 moves for a padded row width `pw`.
fn move_offsets(pw: usize) -> [isize; 8] {
    MOVES.map(|(dc, dr)| dr as isize * pw as isize + dc as isize)
}

/// Whether move `m` from padded cell `i` is allowed: target passable and, for a diagonal step,
/// both straight neighbours passable (no corner cutting).
#[inline]
fn move_allowed(pp: &[bool], pw: usize, i: usize, m: usize, off: isize) -> bool {
    let j = i.wrapping_add(off as usize);
    if !pp[j] {
        return false;
    }
    if m < 4 {
        return true;
    }
    let (dc, dr) = MOVES[m];
    pp[i.wrapping_add(dc as isize as usize)] && pp[i.wrapping_add((dr as isize * pw as isize) as usize)]
}

/// Connected components of the traversable cells under the planner's move set.
///
/// A diagonal step is only allowed when both straight neighbours are passable, and then the
/// two cells are already joined through those neighbours: the components of the 8-connected,
/// no-corner-cutting move set are exactly the 4-connected components. They are labelled by
/// runs: each row is split into runs of passable cells, runs that share a column with a run of
/// the row below are united (union-find over runs, far fewer than cells), then every run's cells
/// get the compact label of its root.
#[derive(Debug, Clone)]
pub(crate) struct Components {
    /// Label per grid cell (row-major), 0 = not traversable, else 1..=count.
    pub labels: Vec<u32>,
    /// Cells per label (index 0 unused, 0).
    pub sizes: Vec<usize>,
}

impl Components {
    /// Labels the passable cells of a `w` x `h` row-major mask.
    pub fn label(mask: &[bool], w: usize, h: usize) -> Self {
        debug_assert_eq!(mask.len(), w * h);
        // Runs as (c0, c1) inclusive; row_first[r] = index of the row's first run.
        let mut runs: Vec<(u32, u32)> = Vec::new();
        let mut row_first: Vec<usize> = Vec::with_capacity(h + 1);
        let mut parent: Vec<u32> = Vec::new();
        for r in 0..h {
            row_first.push(runs.len());
            let row = &mask[r * w..(r + 1) * w];
            let mut c = 0;
            while c < w {
                if !row[c] {
                    c += 1;
                    continue;
                }
                let c0 = c;
                while c < w && row[c] {
                    c += 1;
                }
                let id = runs.len() as u32;
                runs.push((c0 as u32, (c - 1) as u32));
                parent.push(id);
            }
            if r > 0 {
                // Two-pointer merge with the previous row's runs (both sorted by column).
                let (mut a, a_end) = (row_first[r - 1], row_first[r]);
                let (mut b, b_end) = (row_first[r], runs.len());
                while a < a_end && b < b_end {
                    let (ra, rb) = (runs[a], runs[b]);
                    if ra.0 <= rb.1 && rb.0 <= ra.1 {
                        union(&mut parent, a as u32, b as u32);
                    }
                    if ra.1 < rb.1 {
                        a += 1;
                    } else {
                        b += 1;
                    }
                }
            }
        }
        row_first.push(runs.len());
        // Compact labels 1..=count in order of first appearance.
        let mut root_label = vec![0u32; runs.len()];
        let mut sizes = vec![0usize];
        let mut labels = vec![0u32; w * h];
        for r in 0..h {
            for (k, &(c0, c1)) in runs.iter().enumerate().take(row_first[r + 1]).skip(row_first[r]) {
                let root = find(&mut parent, k as u32) as usize;
                if root_label[root] == 0 {
                    sizes.push(0);
                    root_label[root] = (sizes.len() - 1) as u32;
                }
                let l = root_label[root];
                let (c0, c1) = (c0 as usize, c1 as usize);
                labels[r * w + c0..=r * w + c1].fill(l);
                sizes[l as usize] += c1 - c0 + 1;
            }
        }
        Self { labels, sizes }
    }

    /// Number of components.
    pub fn count(&self) -> usize {
        self.sizes.len() - 1
    }
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        // Path halving.
        let gp = parent[parent[x as usize] as usize];
        parent[x as usize] = gp;
        x = gp;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // Keep the smaller id as root: roots are then the first run of their component.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Octile distance in step-cost units between two cells (`70·max + 29·min` of |dcol|, |drow|):
/// the exact cost in free space, a consistent lower bound with obstacles.
#[inline]
fn octile(dc: usize, dr: usize) -> u32 {
    let (lo, hi) = if dc < dr { (dc, dr) } else { (dr, dc) };
    COST_STRAIGHT * hi as u32 + (COST_DIAGONAL - COST_STRAIGHT) * lo as u32
}

/// Result of [`astar`]: the optimal cost and the cell path in padded indices.
#[derive(Debug, Clone)]
pub(crate) struct AstarPath {
    /// Sum of step costs (70/99), the same optimum the Dijkstra flood finds.
    pub cost: u32,
    /// Padded indices from start to goal, both included.
    pub cells: Vec<usize>,
    /// Jump points expanded (for benchmarks and logs).
    pub expanded: usize,
}

/// Search state of one jump point.
#[derive(Debug, Clone, Copy)]
struct Node {
    g: u32,
    /// Padded index of the jump point it was reached from (`u32::MAX` for the start).
    parent: u32,
    closed: bool,
}

/// The jump-point pruned A* search on the padded mask `pp` (row width `pw`).
struct Jps<'a> {
    pp: &'a [bool],
    pw: isize,
    goal: usize,
}

impl Jps<'_> {
    #[inline]
    fn open(&self, i: usize, off: isize) -> bool {
        self.pp[i.wrapping_add(off as usize)]
    }

    /// A straight step into `x` along `(dx, dy)` (one of them 0) has a forced neighbour: a side
    /// cell of `x` is open while the side cell behind it is blocked, so the side cell (and the
    /// diagonal ahead of it) can only be reached optimally through `x`.
    #[inline]
    fn forced_straight(&self, x: usize, dx: isize, dy: isize) -> bool {
        let pw = self.pw;
        if dy == 0 {
            (self.open(x, pw) && !self.open(x, pw - dx)) || (self.open(x, -pw) && !self.open(x, -pw - dx))
        } else {
            (self.open(x, 1) && !self.open(x, 1 - dy * pw)) || (self.open(x, -1) && !self.open(x, -1 - dy * pw))
        }
    }

    /// Walks from `from` along `(dx, dy)` to the next jump point: the goal, a cell with a forced
    /// neighbour (straight moves), or a cell from which a straight walk finds one (diagonal
    /// moves). Returns the cell and the number of steps; `None` at a wall. Diagonal steps need
    /// both straight neighbours open (no corner cutting).
    fn jump(&self, from: usize, dx: isize, dy: isize) -> Option<(usize, u32)> {
        let off = dy * self.pw + dx;
        let diagonal = dx != 0 && dy != 0;
        let mut x = from;
        let mut steps = 0u32;
        loop {
            if diagonal && !(self.open(x, dx) && self.open(x, dy * self.pw)) {
                return None;
            }
            if !self.open(x, off) {
                return None;
            }
            x = x.wrapping_add(off as usize);
            steps += 1;
            if x == self.goal {
                return Some((x, steps));
            }
            if diagonal {
                if self.jump(x, dx, 0).is_some() || self.jump(x, 0, dy).is_some() {
                    return Some((x, steps));
                }
            } else if self.forced_straight(x, dx, dy) {
                return Some((x, steps));
            }
        }
    }

    /// Directions to search from jump point `x` reached along `(dx, dy)` (`(0, 0)` = the start:
    /// all 8): straight keeps its direction plus the forced sides, diagonal keeps its direction
    /// and its two straight components.
    fn directions(&self, x: usize, dx: isize, dy: isize, out: &mut Vec<(isize, isize)>) {
        out.clear();
        let pw = self.pw;
        if dx == 0 && dy == 0 {
            out.extend(MOVES.iter().map(|&(c, r)| (c as isize, r as isize)));
        } else if dx != 0 && dy != 0 {
            out.extend([(dx, dy), (dx, 0), (0, dy)]);
        } else if dy == 0 {
            out.push((dx, 0));
            for s in [1isize, -1] {
                if self.open(x, s * pw) && !self.open(x, s * pw - dx) {
                    out.extend([(0, s), (dx, s)]);
                }
            }
        } else {
            out.push((0, dy));
            for s in [1isize, -1] {
                if self.open(x, s) && !self.open(x, s - dy * pw) {
                    out.extend([(s, 0), (s, dy)]);
                }
            }
        }
    }
}

/// Shortest path from padded index `start` to `goal` on the padded mask `pp` (row width `pw`):
/// A* with the octile heuristic over jump points (jump point search, the variant without
/// corner cutting), which skips the symmetric equal-cost paths of open areas instead of
/// expanding every cell. Costs are the same 70/99 steps as the Dijkstra flood, so the optimum
/// is the same. `None` when `goal` is not reachable (callers check the component labels first).
pub(crate) fn astar(pp: &[bool], pw: usize, start: usize, goal: usize) -> Option<AstarPath> {
    let n = pp.len();
    if start >= n || goal >= n || !pp[start] || !pp[goal] {
        return None;
    }
    let search = Jps { pp, pw: pw as isize, goal };
    let (gc, gr) = (goal % pw, goal / pw);
    let h = |i: usize| octile((i % pw).abs_diff(gc), (i / pw).abs_diff(gr));
    let mut nodes: HashMap<u32, Node> = HashMap::new();
    // Min-heap on (f, h): among equal f the deeper node first.
    let mut open: BinaryHeap<Reverse<(u32, u32, u32)>> = BinaryHeap::new();
    nodes.insert(start as u32, Node { g: 0, parent: u32::MAX, closed: false });
    open.push(Reverse((h(start), h(start), start as u32)));
    let mut dirs = Vec::with_capacity(8);
    let mut expanded = 0usize;
    let sign = |a: usize, b: usize, m: usize| ((a % m) as isize - (b % m) as isize).signum();
    while let Some(Reverse((f, _, iu))) = open.pop() {
        let Some(node) = nodes.get_mut(&iu) else { continue };
        let i = iu as usize;
        if node.closed || node.g + h(i) != f {
            continue; // stale entry
        }
        node.closed = true;
        let (g, parent) = (node.g, node.parent);
        if i == goal {
            return Some(AstarPath { cost: g, cells: unfold(&nodes, pw, goal), expanded });
        }
        expanded += 1;
        let (dx, dy) = if parent == u32::MAX {
            (0, 0)
        } else {
            let p = parent as usize;
            (sign(i, p, pw), ((i / pw) as isize - (p / pw) as isize).signum())
        };
        search.directions(i, dx, dy, &mut dirs);
        for &(ddx, ddy) in &dirs {
            let Some((j, steps)) = search.jump(i, ddx, ddy) else { continue };
            let step = if ddx != 0 && ddy != 0 { COST_DIAGONAL } else { COST_STRAIGHT };
            let ng = g + steps * step;
            let e = nodes.entry(j as u32).or_insert(Node { g: u32::MAX, parent: iu, closed: false });
            if !e.closed && ng < e.g {
                e.g = ng;
                e.parent = iu;
                let hj = h(j);
                open.push(Reverse((ng + hj, hj, j as u32)));
            }
        }
    }
    None
}

/// The cells of the jump-point chain ending at `goal`, start first (consecutive jump points lie
/// on one straight or diagonal line).
fn unfold(nodes: &HashMap<u32, Node>, pw: usize, goal: usize) -> Vec<usize> {
    let mut cells = vec![goal];
    let mut x = goal;
    while let Some(node) = nodes.get(&(x as u32)) {
        if node.parent == u32::MAX || cells.len() > nodes.len() * pw {
            break;
        }
        let p = node.parent as usize;
        let dc = ((p % pw) as isize - (x % pw) as isize).signum();
        let dr = ((p / pw) as isize - (x / pw) as isize).signum();
        let off = dr * pw as isize + dc;
        while x != p {
            x = x.wrapping_add(off as usize);
            cells.push(x);
        }
    }
    cells.reverse();
    cells
}

/// Full flood from padded index `start`: bucket-queue Dijkstra over the padded mask. Returns
/// the cost per padded cell (`u32::MAX` = unreachable), the move index that reached each cell
/// ([`NO_PARENT`] for the start and unreached cells) and the number of cells reached.
pub(crate) fn dijkstra(pp: &[bool], pw: usize, start: usize) -> (Vec<u32>, Vec<u8>, usize) {
    let n = pp.len();
    let mut cost = vec![u32::MAX; n];
    let mut parent = vec![NO_PARENT; n];
    let mut buckets: Vec<Vec<u32>> = (0..DIJKSTRA_BUCKETS).map(|_| Vec::new()).collect();
    cost[start] = 0;
    buckets[0].push(start as u32);
    let mut pending = 1usize;
    let mut reached = 0usize;
    let mut d: u32 = 0;
    let offsets = move_offsets(pw);
    while pending > 0 {
        let b = d as usize % DIJKSTRA_BUCKETS;
        let mut bucket = std::mem::take(&mut buckets[b]);
        // Steps cost 70 or 99 < DIJKSTRA_BUCKETS, so nothing is pushed into bucket `b` while it drains.
        for &iu in &bucket {
            let i = iu as usize;
            if cost[i] != d {
                continue;
            }
            reached += 1;
            for (m, &off) in offsets.iter().enumerate() {
                if !move_allowed(pp, pw, i, m, off) {
                    continue;
                }
                let j = i.wrapping_add(off as usize);
                let nd = d + if m < 4 { COST_STRAIGHT } else { COST_DIAGONAL };
                if nd < cost[j] {
                    cost[j] = nd;
                    parent[j] = m as u8;
                    buckets[nd as usize % DIJKSTRA_BUCKETS].push(j as u32);
                    pending += 1;
                }
            }
        }
        pending -= bucket.len();
        bucket.clear();
        buckets[b] = bucket;
        d += 1;
    }
    (cost, parent, reached)
}

/// Walks the Dijkstra parents back from padded index `goal`; padded indices, start first.
pub(crate) fn backtrack(parent: &[u8], pw: usize, goal: usize) -> Vec<usize> {
    let offsets = move_offsets(pw);
    let mut out = vec![goal];
    let mut p = goal;
    while let Some(&m) = parent.get(p) {
        if m == NO_PARENT || out.len() > parent.len() {
            break;
        }
        p = p.wrapping_sub(offsets[m as usize] as usize);
        out.push(p);
    }
    out.reverse();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pad(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
        let mut p = vec![false; (w + 2) * (h + 2)];
        for r in 0..h {
            p[(r + 1) * (w + 2) + 1..(r + 1) * (w + 2) + 1 + w].copy_from_slice(&mask[r * w..(r + 1) * w]);
        }
        p
    }

    #[test]
    fn labels_follow_four_connectivity() {
        // Two cells touching only diagonally are separate (no corner cutting); a U shape is one.
        let rows = ["#.#..", ".#...", "....#", "###.#", "..#.."];
        let (w, h) = (5, rows.len());
        let mask: Vec<bool> = rows.iter().flat_map(|r| r.bytes().map(|b| b == b'.')).collect();
        let c = Components::label(&mask, w, h);
        let at = |col: usize, row: usize| c.labels[row * w + col];
        assert_eq!(at(0, 0), 0);
        assert_ne!(at(1, 0), 0);
        assert_ne!(at(1, 0), at(0, 1), "diagonal contact only");
        assert_eq!(at(0, 1), at(3, 4), "joined through row 2 and the gap in row 3");
        assert_ne!(at(0, 4), at(3, 4), "walled off");
        assert_eq!(c.sizes.iter().sum::<usize>(), mask.iter().filter(|m| **m).count());
        // Every label's size matches its cell count.
        for l in 1..=c.count() {
            assert_eq!(c.sizes[l], c.labels.iter().filter(|x| **x as usize == l).count());
        }
    }

    #[test]
    fn astar_cost_matches_dijkstra() {
        let (w, h) = (40usize, 30usize);
        let mut mask = vec![true; w * h];
        for r in 0..25 {
            mask[r * w + 20] = false;
        }
        for c in 5..35 {
            mask[10 * w + c] = c == 12;
        }
        let pp = pad(&mask, w, h);
        let pw = w + 2;
        let s = 2 * pw + 2;
        let (cost, _, _) = dijkstra(&pp, pw, s);
        for goal in [3 * pw + 38, 28 * pw + 39, 12 * pw + 12, s] {
            let p = astar(&pp, pw, s, goal).expect("reachable");
            assert_eq!(p.cost, cost[goal]);
            assert_eq!((p.cells[0], *p.cells.last().expect("non-empty")), (s, goal));
        }
        assert!(astar(&pp, pw, s, 0).is_none(), "border cell");
    }

    /// Jump-point A* against the flood on random masks: the same optimal cost to every reachable
    /// cell, a path of allowed moves whose step costs add up to it, `None` elsewhere.
    #[test]
    fn astar_matches_dijkstra_on_random_masks() {
        let mut state = 0x1234_5678_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut compared = 0;
        for k in 0..40 {
            let (w, h) = (5 + (next() % 30) as usize, 5 + (next() % 30) as usize);
            let density = [10, 25, 35, 45][k % 4];
            let mask: Vec<bool> = (0..w * h).map(|_| next() % 100 >= density).collect();
            let pp = pad(&mask, w, h);
            let pw = w + 2;
            let Some(s) = (0..pp.len()).find(|&i| pp[i] && next() % 4 == 0) else { continue };
            let (cost, _, _) = dijkstra(&pp, pw, s);
            for goal in 0..pp.len() {
                match astar(&pp, pw, s, goal) {
                    Some(p) => {
                        assert_eq!(p.cost, cost[goal], "mask {k} goal {goal}");
                        let mut sum = 0;
                        for st in p.cells.windows(2) {
                            let m = (0..8).find(|&m| st[0].wrapping_add(move_offsets(pw)[m] as usize) == st[1]);
                            let m = m.expect("8-neighbour step");
                            assert!(move_allowed(&pp, pw, st[0], m, move_offsets(pw)[m]), "mask {k}: corner cut");
                            sum += if m < 4 { COST_STRAIGHT } else { COST_DIAGONAL };
                        }
                        assert_eq!(sum, p.cost);
                        compared += 1;
                    }
                    None => assert_eq!(cost.get(goal).copied().unwrap_or(u32::MAX), u32::MAX, "mask {k} goal {goal}"),
                }
            }
        }
        assert!(compared > 2000, "{compared}");
    }
}
