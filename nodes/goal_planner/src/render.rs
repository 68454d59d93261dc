//! Top-down picture of a grid with a planned path and goal (for the CLI's `--png` and reports).

use image::{Rgb, RgbImage};

use crate::{CellState, GoalPlan, Grid};

/// A labelled point to draw on top of the grid (e.g. instance centroids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderMark {
    /// Map-frame position, m.
    pub xy_m: [f64; 2],
    /// Colour.
    pub rgb: [u8; 3],
}

const UNKNOWN: Rgb<u8> = Rgb([150, 150, 150]);
const FREE: Rgb<u8> = Rgb([245, 245, 245]);
const INFLATED: Rgb<u8> = Rgb([250, 205, 180]);
const OCCUPIED: Rgb<u8> = Rgb([25, 25, 25]);
const PATH: Rgb<u8> = Rgb([30, 90, 230]);
const START: Rgb<u8> = Rgb([20, 170, 40]);
const GOAL: Rgb<u8> = Rgb([220, 20, 30]);
const TARGET: Rgb<u8> = Rgb([200, 0, 200]);

/// Draws the grid (unknown grey, free white, inflated peach, occupied black) with +y up,
/// `pixels_per_cell` pixels per cell, then the path (blue), start (green), target point
/// (magenta), goal (red disc with a heading line) and `marks`.
pub fn render_top_down(grid: &Grid, plan: Option<&GoalPlan>, marks: &[RenderMark], pixels_per_cell: u32) -> RgbImage {
    let s = pixels_per_cell.max(1);
    let (w, h) = (grid.width_cells(), grid.height_cells());
    let mut img = RgbImage::from_pixel(w * s, h * s, UNKNOWN);
    for row in 0..h {
        for col in 0..w {
            let i = grid.index([col, row]);
            let c = match grid.cells()[i] {
                CellState::Unknown => UNKNOWN,
                CellState::Occupied => OCCUPIED,
                CellState::Free if grid.traversable_at(i) => FREE,
                CellState::Free => INFLATED,
            };
            fill_cell(&mut img, grid, [col, row], s, c);
        }
    }
    // Pixel coordinates (x right, y down) of a map point.
    let to_px = |xy: [f64; 2]| {
        let o = grid.origin_xy_m();
        let r = grid.resolution_m();
        let px = (xy[0] - o[0]) / r * f64::from(s);
        let py = f64::from(h * s) - (xy[1] - o[1]) / r * f64::from(s);
        (px, py)
    };
    let disc_r = (f64::from(s) * 2.5).max(3.0);
    if let Some(p) = plan {
        for c in &p.path_cells {
            fill_cell(&mut img, grid, *c, s, PATH);
        }
        draw_disc(&mut img, to_px(grid.cell_center_m(p.start_cell)), disc_r, START);
        draw_cross(&mut img, to_px(p.target_xy_m), disc_r, TARGET);
        let g = to_px([p.goal.x_m, p.goal.y_m]);
        draw_disc(&mut img, g, disc_r, GOAL);
        let len = disc_r * 3.0;
        let tip = (g.0 + len * p.goal.yaw_rad.cos(), g.1 - len * p.goal.yaw_rad.sin());
        draw_line(&mut img, g, tip, GOAL);
    }
    for m in marks {
        draw_cross(&mut img, to_px(m.xy_m), disc_r * 0.8, Rgb(m.rgb));
    }
    img
}

fn fill_cell(img: &mut RgbImage, grid: &Grid, cell: [u32; 2], s: u32, c: Rgb<u8>) {
    let top = (grid.height_cells() - 1 - cell[1]) * s;
    for dy in 0..s {
        for dx in 0..s {
            img.put_pixel(cell[0] * s + dx, top + dy, c);
        }
    }
}

fn put(img: &mut RgbImage, x: f64, y: f64, c: Rgb<u8>) {
    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn draw_disc(img: &mut RgbImage, (cx, cy): (f64, f64), r: f64, c: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, cx + dx as f64, cy + dy as f64, c);
            }
        }
    }
}

fn draw_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for (ox, oy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)] {
            put(img, x + ox, y + oy, c);
        }
    }
}

fn draw_cross(img: &mut RgbImage, (cx, cy): (f64, f64), r: f64, c: Rgb<u8>) {
    draw_line(img, (cx - r, cy - r), (cx + r, cy + r), c);
    draw_line(img, (cx - r, cy + r), (cx + r, cy - r), c);
}
