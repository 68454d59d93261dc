//! The furnished room a seed stands for, as a list of primitive parts.
//!
//! The room spans `[0, W] x [0, D]` in the `map` frame (z up, REP 103), floor at z = 0. The robot
//! starts near the doorway in the near wall (y = 0), looking along +y. The arrangement is fixed
//! in its outline, so that the query generator can rely on it, and randomised in sizes, positions,
//! colours and a left/right mirror:
//!
//! - far wall: a sofa with a floor lamp in the corner; a dining table with four chairs around it
//!   (one between the sofa and the table, two on the side facing the robot, one beyond), a bottle
//!   on the table;
//! - the wall on the sofa's side: a TV on a low cabinet, a plant in the near corner, a doorway;
//! - the other wall: a bed with a nightstand and a table lamp, a shelf with a bottle on it, a plant
//!   in the far corner;
//! - near wall: a second shelf and the doorway the robot came through.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// A primitive solid, in its own frame (z up, centred at the part's centre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// A box with half side lengths, m.
    Box {
        /// Half extents along x, y, z, m.
        half_m: [f64; 3],
    },
    /// A cylinder about z.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Half the height, m.
        half_height_m: f64,
    },
    /// A sphere.
    Ball {
        /// Radius, m.
        radius_m: f64,
    },
}

/// How a part's albedo varies over its surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Texture {
    /// One colour.
    Plain,
    /// A checkerboard of square cells in world x/y/z, m.
    Checker {
        /// Cell side, m.
        cell_m: f64,
    },
    /// Floor planks along x.
    Planks {
        /// Plank width, m.
        width_m: f64,
    },
    /// Vertical stripes (wallpaper), period in m.
    Stripes {
        /// Stripe period, m.
        period_m: f64,
    },
    /// Hashed speckle (foliage, fabric).
    Speckle {
        /// Speckle size, m.
        cell_m: f64,
    },
}

/// One primitive of the scene: shape, pose (yaw about z only), owning object, material.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// The solid.
    pub shape: Shape,
    /// Centre in the map frame, m.
    pub center_m: [f64; 3],
    /// Rotation about z, rad.
    pub yaw_rad: f64,
    /// Ground-truth instance id, 0 for structure (walls, floor, ceiling).
    pub object_id: u32,
    /// Diffuse colour, linear 0..1.
    pub albedo: [f32; 3],
    /// Surface pattern.
    pub texture: Texture,
    /// Whether the part blocks a ground robot (false for floor, ceiling, lintels).
    pub obstacle: bool,
}

impl Part {
    /// Axis-aligned bounds in the map frame, m: (min, max).
    pub fn aabb_m(&self) -> ([f64; 3], [f64; 3]) {
        let c = self.center_m;
        let e = match self.shape {
            Shape::Box { half_m } => {
                let (s, co) = self.yaw_rad.sin_cos();
                let (s, co) = (s.abs(), co.abs());
                [co * half_m[0] + s * half_m[1], s * half_m[0] + co * half_m[1], half_m[2]]
            }
            Shape::Cylinder { radius_m, half_height_m } => [radius_m, radius_m, half_height_m],
            Shape::Ball { radius_m } => [radius_m; 3],
        };
        ([c[0] - e[0], c[1] - e[1], c[2] - e[2]], [c[0] + e[0], c[1] + e[1], c[2] + e[2]])
    }
}

/// One furniture object: a class label, a heading and the parts it is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayoutObject {
    /// Instance id (1-based, the value in the instance-id image).
    pub id: u32,
    /// Class label as the label table names it (`chair`, `tv`, ...).
    pub label: String,
    /// Heading of the object's intrinsic front about z, rad, for objects that have a front.
    pub front_yaw_rad: Option<f64>,
    /// Indices into [`Layout::parts`].
    pub parts: Vec<usize>,
}

/// A gap in a wall, as the segment it spans on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Doorway {
    /// One end, m.
    pub from_xy_m: [f64; 2],
    /// Other end, m.
    pub to_xy_m: [f64; 2],
    /// Height of the opening, m.
    pub height_m: f64,
}

/// A whole room: structure and furniture parts, objects, doorways, the robot's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// The seed it was made from.
    pub seed: u64,
    /// Inner size of the room along x and y, m.
    pub room_size_m: [f64; 2],
    /// Floor-to-ceiling height, m.
    pub wall_height_m: f64,
    /// Whether the design was mirrored left/right.
    pub mirrored: bool,
    /// Every primitive.
    pub parts: Vec<Part>,
    /// Furniture objects, ids 1..=n in order.
    pub objects: Vec<LayoutObject>,
    /// Openings in the walls.
    pub doorways: Vec<Doorway>,
    /// Robot start: floor position (x, y) in m and heading in rad.
    pub start_xy_yaw: [f64; 3],
}

const WALL_T: f64 = 0.1;
const DOOR_H: f64 = 2.05;

struct Builder {
    rng: ChaCha8Rng,
    w: f64,
    mirror: bool,
    parts: Vec<Part>,
    objects: Vec<LayoutObject>,
}

/// An object being built: its floor origin and heading in design coordinates.
#[derive(Clone, Copy)]
struct Frame {
    x: f64,
    y: f64,
    yaw: f64,
    id: u32,
}

impl Builder {
    fn j(&mut self, a: f64) -> f64 {
        self.rng.random_range(-a..=a)
    }

    fn pick(&mut self, palette: &[[f32; 3]]) -> [f32; 3] {
        let i = self.rng.random_range(0..palette.len());
        let base = palette[i];
        let k = self.rng.random_range(0.9f32..1.1);
        [(base[0] * k).min(1.0), (base[1] * k).min(1.0), (base[2] * k).min(1.0)]
    }

    fn map_xy(&self, x: f64, y: f64) -> [f64; 2] {
        if self.mirror {
            [self.w - x, y]
        } else {
            [x, y]
        }
    }

    fn map_yaw(&self, yaw: f64) -> f64 {
        let y = if self.mirror { PI - yaw } else { yaw };
        y.sin().atan2(y.cos())
    }

    /// Adds a structure part given in design coordinates.
    fn structure(&mut self, shape: Shape, c: [f64; 3], albedo: [f32; 3], texture: Texture, obstacle: bool) {
        let [x, y] = self.map_xy(c[0], c[1]);
        self.parts.push(Part { shape, center_m: [x, y, c[2]], yaw_rad: 0.0, object_id: 0, albedo, texture, obstacle });
    }

    fn begin(&mut self, label: &str, x: f64, y: f64, yaw: f64, has_front: bool) -> Frame {
        let id = self.objects.len() as u32 + 1;
        let front_yaw_rad = has_front.then(|| self.map_yaw(yaw));
        self.objects.push(LayoutObject { id, label: label.to_string(), front_yaw_rad, parts: Vec::new() });
        Frame { x, y, yaw, id }
    }

    /// Adds a part at `local` (object frame: x front, z up) with an extra local yaw.
    fn part(&mut self, f: Frame, shape: Shape, local: [f64; 3], albedo: [f32; 3], texture: Texture) {
        let (s, c) = f.yaw.sin_cos();
        let dx = c * local[0] - s * local[1];
        let dy = s * local[0] + c * local[1];
        let [x, y] = self.map_xy(f.x + dx, f.y + dy);
        let part = Part {
            shape,
            center_m: [x, y, local[2]],
            yaw_rad: self.map_yaw(f.yaw),
            object_id: f.id,
            albedo,
            texture,
            obstacle: true,
        };
        let idx = self.parts.len();
        self.parts.push(part);
        if let Some(o) = self.objects.get_mut(f.id as usize - 1) {
            o.parts.push(idx);
        }
    }
}

fn bx(hx: f64, hy: f64, hz: f64) -> Shape {
    Shape::Box { half_m: [hx, hy, hz] }
}

fn cyl(r: f64, hh: f64) -> Shape {
    Shape::Cylinder { radius_m: r, half_height_m: hh }
}

const WOOD: [[f32; 3]; 4] = [[0.55, 0.38, 0.22], [0.42, 0.28, 0.16], [0.68, 0.52, 0.34], [0.30, 0.20, 0.12]];
const FABRIC: [[f32; 3]; 5] =
    [[0.20, 0.30, 0.55], [0.55, 0.20, 0.20], [0.25, 0.45, 0.30], [0.45, 0.45, 0.48], [0.60, 0.50, 0.30]];
const CHAIR: [[f32; 3]; 4] = [[0.75, 0.25, 0.15], [0.15, 0.35, 0.65], [0.85, 0.70, 0.20], [0.30, 0.30, 0.30]];
const LEAF: [[f32; 3]; 3] = [[0.15, 0.45, 0.15], [0.25, 0.55, 0.20], [0.10, 0.35, 0.18]];
const GLASS: [[f32; 3]; 3] = [[0.10, 0.45, 0.20], [0.15, 0.30, 0.60], [0.55, 0.35, 0.10]];

fn chair(b: &mut Builder, x: f64, y: f64, yaw: f64, color: [f32; 3]) {
    let yaw = yaw + b.j(0.08);
    let f = b.begin("chair", x, y, yaw, true);
    let leg = [0.5 * color[0], 0.5 * color[1], 0.5 * color[2]];
    for (lx, ly) in [(0.18, 0.18), (0.18, -0.18), (-0.18, 0.18), (-0.18, -0.18)] {
        b.part(f, cyl(0.018, 0.21), [lx, ly, 0.21], leg, Texture::Plain);
    }
    b.part(f, bx(0.22, 0.22, 0.025), [0.0, 0.0, 0.445], color, Texture::Plain);
    b.part(f, bx(0.025, 0.22, 0.24), [-0.2, 0.0, 0.71], color, Texture::Plain);
}

fn lamp(b: &mut Builder, x: f64, y: f64, base_z: f64, floor: bool) {
    let f = b.begin("lamp", x, y, 0.0, false);
    let metal = b.pick(&[[0.2, 0.2, 0.22], [0.7, 0.65, 0.5]]);
    let shade = b.pick(&[[0.95, 0.92, 0.80], [0.90, 0.85, 0.70], [0.85, 0.88, 0.92]]);
    if floor {
        b.part(f, cyl(0.15, 0.015), [0.0, 0.0, base_z + 0.015], metal, Texture::Plain);
        b.part(f, cyl(0.015, 0.7), [0.0, 0.0, base_z + 0.73], metal, Texture::Plain);
        b.part(f, cyl(0.2, 0.13), [0.0, 0.0, base_z + 1.5], shade, Texture::Plain);
    } else {
        b.part(f, cyl(0.07, 0.01), [0.0, 0.0, base_z + 0.01], metal, Texture::Plain);
        b.part(f, cyl(0.012, 0.15), [0.0, 0.0, base_z + 0.17], metal, Texture::Plain);
        b.part(f, cyl(0.12, 0.09), [0.0, 0.0, base_z + 0.38], shade, Texture::Plain);
    }
}

fn bottle(b: &mut Builder, x: f64, y: f64, base_z: f64) {
    let f = b.begin("bottle", x, y, 0.0, false);
    let c = b.pick(&GLASS);
    b.part(f, cyl(0.035, 0.1), [0.0, 0.0, base_z + 0.1], c, Texture::Plain);
    b.part(f, cyl(0.013, 0.04), [0.0, 0.0, base_z + 0.24], c, Texture::Plain);
}

fn plant(b: &mut Builder, x: f64, y: f64) {
    let f = b.begin("plant", x, y, 0.0, false);
    let pot = b.pick(&[[0.70, 0.35, 0.20], [0.85, 0.85, 0.82], [0.25, 0.25, 0.28]]);
    let leaf = b.pick(&LEAF);
    let r = 0.26 + b.j(0.04);
    b.part(f, cyl(0.15, 0.15), [0.0, 0.0, 0.15], pot, Texture::Plain);
    b.part(f, Shape::Ball { radius_m: r }, [0.0, 0.0, 0.3 + r * 0.95], leaf, Texture::Speckle { cell_m: 0.04 });
}

fn shelf(b: &mut Builder, x: f64, y: f64, yaw: f64) -> f64 {
    let f = b.begin("shelf", x, y, yaw, true);
    let wood = b.pick(&WOOD);
    b.part(f, bx(0.01, 0.45, 0.9), [-0.165, 0.0, 0.9], wood, Texture::Plain);
    for side in [0.44, -0.44] {
        b.part(f, bx(0.175, 0.01, 0.9), [0.0, side, 0.9], wood, Texture::Plain);
    }
    let boards = [0.05, 0.5, 0.95, 1.4, 1.788];
    for z in boards {
        b.part(f, bx(0.17, 0.43, 0.012), [0.0, 0.0, z], wood, Texture::Plain);
    }
    0.95 + 0.012
}

/// Which furniture arrangement a seed is dressed with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "snake_case")]
pub enum LayoutStyle {
    /// The fixed outline of the module docs (sofa, dining table with four chairs, bed, shelves).
    #[default]
    Standard,
    /// A cluttered room: a dining set of 4–8 chairs pushed in with gaps under 10 cm, a sofa with
    /// armchairs side by side, desks side by side with office chairs and monitors, shelves side
    /// by side holding small objects, objects half hidden behind others ([`generate_clutter`]).
    Clutter,
}

impl LayoutStyle {
    /// The layout of `seed` in this style.
    pub fn generate(self, seed: u64) -> Layout {
        match self {
            LayoutStyle::Standard => generate_layout(seed),
            LayoutStyle::Clutter => generate_clutter(seed),
        }
    }
}

/// The empty room shared by every style: floor, ceiling, walls with two doorways, an outer shell.
struct Room {
    b: Builder,
    d: f64,
    h: f64,
    doorways: Vec<Doorway>,
}

fn room(seed: u64) -> Room {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    let w: f64 = rng.random_range(6.6..7.4);
    let d: f64 = rng.random_range(5.6..6.2);
    let h: f64 = rng.random_range(2.5..2.8);
    let mirror = rng.random_bool(0.5);
    let mut b = Builder { rng, w, mirror, parts: Vec::new(), objects: Vec::new() };

    // Structure: floor, ceiling, walls with two doorways, an outer shell seen through them.
    let floor_c = b.pick(&WOOD);
    let wall_c = b.pick(&[[0.85, 0.83, 0.78], [0.78, 0.82, 0.85], [0.88, 0.80, 0.72]]);
    b.structure(
        bx(w * 0.5 + 3.0, d * 0.5 + 3.0, 0.05),
        [w * 0.5, d * 0.5, -0.05],
        floor_c,
        Texture::Planks { width_m: 0.18 },
        false,
    );
    b.structure(
        bx(w * 0.5 + 3.0, d * 0.5 + 3.0, 0.05),
        [w * 0.5, d * 0.5, h + 0.05],
        [0.92, 0.92, 0.9],
        Texture::Plain,
        false,
    );
    let shell_c = [0.6, 0.6, 0.62];
    let (sw, sd) = (w * 0.5 + 2.5, d * 0.5 + 2.5);
    b.structure(bx(0.05, sd, h * 0.5), [w * 0.5 - sw, d * 0.5, h * 0.5], shell_c, Texture::Plain, true);
    b.structure(bx(0.05, sd, h * 0.5), [w * 0.5 + sw, d * 0.5, h * 0.5], shell_c, Texture::Plain, true);
    b.structure(bx(sw, 0.05, h * 0.5), [w * 0.5, d * 0.5 - sd, h * 0.5], shell_c, Texture::Plain, true);
    b.structure(bx(sw, 0.05, h * 0.5), [w * 0.5, d * 0.5 + sd, h * 0.5], shell_c, Texture::Plain, true);

    let door_near = (w * 0.5 - 0.45 + b.j(0.1), 0.9);
    let door_left = (0.95 + b.j(0.05), 0.9);
    let stripes = Texture::Stripes { period_m: 0.25 };
    // Wall segments along x at y = -t/2 (near, with a door) and y = d + t/2 (far).
    let wall_x = |b: &mut Builder, y: f64, x0: f64, x1: f64| {
        b.structure(bx((x1 - x0) * 0.5, WALL_T * 0.5, h * 0.5), [(x0 + x1) * 0.5, y, h * 0.5], wall_c, stripes, true);
    };
    let wall_y = |b: &mut Builder, x: f64, y0: f64, y1: f64| {
        b.structure(bx(WALL_T * 0.5, (y1 - y0) * 0.5, h * 0.5), [x, (y0 + y1) * 0.5, h * 0.5], wall_c, stripes, true);
    };
    let (dn0, dn1) = (door_near.0, door_near.0 + door_near.1);
    wall_x(&mut b, -WALL_T * 0.5, -WALL_T, dn0);
    wall_x(&mut b, -WALL_T * 0.5, dn1, w + WALL_T);
    let lintel_h = (h - DOOR_H) * 0.5;
    b.structure(
        bx(door_near.1 * 0.5, WALL_T * 0.5, lintel_h),
        [(dn0 + dn1) * 0.5, -WALL_T * 0.5, DOOR_H + lintel_h],
        wall_c,
        stripes,
        false,
    );
    wall_x(&mut b, d + WALL_T * 0.5, -WALL_T, w + WALL_T);
    let (dl0, dl1) = (door_left.0, door_left.0 + door_left.1);
    wall_y(&mut b, -WALL_T * 0.5, 0.0, dl0);
    wall_y(&mut b, -WALL_T * 0.5, dl1, d);
    b.structure(
        bx(WALL_T * 0.5, door_left.1 * 0.5, lintel_h),
        [-WALL_T * 0.5, (dl0 + dl1) * 0.5, DOOR_H + lintel_h],
        wall_c,
        stripes,
        false,
    );
    wall_y(&mut b, w + WALL_T * 0.5, 0.0, d);
    let doorways = vec![
        Doorway { from_xy_m: b.map_xy(dn0, 0.0), to_xy_m: b.map_xy(dn1, 0.0), height_m: DOOR_H },
        Doorway { from_xy_m: b.map_xy(0.0, dl0), to_xy_m: b.map_xy(0.0, dl1), height_m: DOOR_H },
    ];
    Room { b, d, h, doorways }
}

/// Builds the room for `seed`. The same seed always gives the same layout, bit for bit.
pub fn generate_layout(seed: u64) -> Layout {
    let Room { mut b, d, h, doorways } = room(seed);
    let w = b.w;
    let mirror = b.mirror;

    // Far wall: sofa, floor lamp in the corner.
    let sofa_x = 1.6 + b.j(0.08);
    let f = b.begin("sofa", sofa_x, d - 0.5, -FRAC_PI_2, true);
    let fabric = b.pick(&FABRIC);
    let cushion = [fabric[0] * 1.15, fabric[1] * 1.15, fabric[2] * 1.15];
    let weave = Texture::Speckle { cell_m: 0.03 };
    b.part(f, bx(0.45, 1.0, 0.21), [0.0, 0.0, 0.21], fabric, weave);
    b.part(f, bx(0.1, 1.0, 0.225), [-0.35, 0.0, 0.645], fabric, weave);
    for side in [0.91, -0.91] {
        b.part(f, bx(0.35, 0.09, 0.1), [0.1, side, 0.52], fabric, weave);
        b.part(f, bx(0.3, 0.4, 0.06), [0.12, side * 0.48, 0.48], cushion, weave);
    }
    lamp(&mut b, 0.25, d - 0.3, 0.0, true);

    // Dining table with four chairs and a bottle.
    let tx = 4.2 + b.j(0.1);
    let ty = d - 1.25 + b.j(0.05);
    let f = b.begin("table", tx, ty, 0.0, false);
    let wood = b.pick(&WOOD);
    b.part(f, bx(0.6, 0.4, 0.02), [0.0, 0.0, 0.73], wood, Texture::Plain);
    for (lx, ly) in [(0.52, 0.32), (0.52, -0.32), (-0.52, 0.32), (-0.52, -0.32)] {
        b.part(f, cyl(0.03, 0.355), [lx, ly, 0.355], wood, Texture::Plain);
    }
    let chair_c = b.pick(&CHAIR);
    chair(&mut b, tx - 0.98, ty, 0.0, chair_c);
    chair(&mut b, tx - 0.3, ty - 0.76, FRAC_PI_2, chair_c);
    chair(&mut b, tx + 0.3, ty - 0.76, FRAC_PI_2, chair_c);
    chair(&mut b, tx + 0.98, ty, PI, chair_c);
    let (bxo, byo) = (b.j(0.3), 0.1 + b.j(0.1));
    bottle(&mut b, tx + bxo, ty + byo, 0.75);

    // Sofa side wall: TV on a cabinet, plant in the near corner.
    let tv_y = 2.7 + b.j(0.1);
    let f = b.begin("cabinet", 0.23, tv_y, 0.0, true);
    let cab = b.pick(&WOOD);
    b.part(f, bx(0.22, 0.7, 0.25), [0.0, 0.0, 0.25], cab, Texture::Plain);
    let f = b.begin("tv", 0.2, tv_y, 0.0, true);
    b.part(f, bx(0.08, 0.15, 0.02), [0.0, 0.0, 0.52], [0.1, 0.1, 0.1], Texture::Plain);
    b.part(f, bx(0.03, 0.5, 0.3), [0.0, 0.0, 0.85], [0.05, 0.05, 0.07], Texture::Plain);
    plant(&mut b, 0.35, 0.35);

    // Other wall: bed, nightstand with a lamp, shelf with a bottle, plant in the far corner.
    let bed_y = 1.35 + b.j(0.05);
    let f = b.begin("bed", w - 1.0, bed_y, PI, true);
    let frame = b.pick(&WOOD);
    let sheet = b.pick(&[[0.92, 0.92, 0.95], [0.75, 0.82, 0.92], [0.90, 0.80, 0.80]]);
    b.part(f, bx(1.0, 0.7, 0.15), [0.0, 0.0, 0.15], frame, Texture::Plain);
    b.part(f, bx(0.97, 0.67, 0.1), [0.0, 0.0, 0.4], sheet, Texture::Checker { cell_m: 0.2 });
    b.part(f, bx(0.03, 0.7, 0.45), [-0.985, 0.0, 0.45], frame, Texture::Plain);
    for side in [0.3, -0.3] {
        b.part(f, bx(0.15, 0.25, 0.06), [-0.75, side, 0.56], [0.97, 0.97, 0.97], Texture::Plain);
    }
    let f = b.begin("nightstand", w - 0.25, 2.35, PI, true);
    let ns = b.pick(&WOOD);
    b.part(f, bx(0.2, 0.22, 0.25), [0.0, 0.0, 0.25], ns, Texture::Plain);
    lamp(&mut b, w - 0.25, 2.35, 0.5, false);
    let shelf_y = d - 1.25 + b.j(0.05);
    let board_z = shelf(&mut b, w - 0.18, shelf_y, PI);
    bottle(&mut b, w - 0.2, shelf_y + 0.2, board_z);
    plant(&mut b, w - 0.35, d - 0.35);

    // Near wall: second shelf.
    let shelf_x = 2.4 + b.j(0.05);
    shelf(&mut b, shelf_x, 0.18, FRAC_PI_2);

    let [sx, sy] = b.map_xy(w * 0.5, 0.95);
    let start_xy_yaw = [sx, sy, FRAC_PI_2];
    Layout {
        seed,
        room_size_m: [w, d],
        wall_height_m: h,
        mirrored: mirror,
        parts: b.parts,
        objects: b.objects,
        doorways,
        start_xy_yaw,
    }
}

/// A dining chair seen as a 0.44 m wide seat, facing `yaw` (towards the table).
fn dining_chair(b: &mut Builder, x: f64, y: f64, yaw: f64, color: [f32; 3]) {
    chair(b, x, y, yaw, color);
}

/// An armchair (label `chair`): a low upholstered block with arms and a back, 0.8 m wide.
fn armchair(b: &mut Builder, x: f64, y: f64, yaw: f64, fabric: [f32; 3]) {
    let f = b.begin("chair", x, y, yaw, true);
    let weave = Texture::Speckle { cell_m: 0.03 };
    b.part(f, bx(0.4, 0.4, 0.2), [0.0, 0.0, 0.2], fabric, weave);
    b.part(f, bx(0.1, 0.4, 0.25), [-0.3, 0.0, 0.65], fabric, weave);
    for side in [0.32, -0.32] {
        b.part(f, bx(0.3, 0.08, 0.1), [0.1, side, 0.5], fabric, weave);
    }
}

/// An office chair: a five-star base as a disc, a column, a seat and a back.
fn office_chair(b: &mut Builder, x: f64, y: f64, yaw: f64, color: [f32; 3]) {
    let yaw = yaw + b.j(0.15);
    let f = b.begin("chair", x, y, yaw, true);
    let metal = [0.15, 0.15, 0.16];
    b.part(f, cyl(0.28, 0.025), [0.0, 0.0, 0.05], metal, Texture::Plain);
    b.part(f, cyl(0.03, 0.17), [0.0, 0.0, 0.25], metal, Texture::Plain);
    b.part(f, bx(0.24, 0.24, 0.04), [0.0, 0.0, 0.46], color, Texture::Plain);
    b.part(f, bx(0.03, 0.22, 0.25), [-0.22, 0.0, 0.8], color, Texture::Plain);
}

/// A shelf `half_width_m` wide (half) with four boards; returns the board heights above the
/// floor that can hold objects.
fn wide_shelf(b: &mut Builder, x: f64, y: f64, yaw: f64, half_width_m: f64) -> [f64; 3] {
    let f = b.begin("shelf", x, y, yaw, true);
    let wood = b.pick(&WOOD);
    b.part(f, bx(0.01, half_width_m, 0.9), [-0.165, 0.0, 0.9], wood, Texture::Plain);
    for side in [half_width_m - 0.01, -(half_width_m - 0.01)] {
        b.part(f, bx(0.175, 0.01, 0.9), [0.0, side, 0.9], wood, Texture::Plain);
    }
    for z in [0.05, 0.5, 0.95, 1.4, 1.788] {
        b.part(f, bx(0.17, half_width_m - 0.02, 0.012), [0.0, 0.0, z], wood, Texture::Plain);
    }
    [0.512, 0.962, 1.412]
}

/// A small object standing at (`x`, `y`) on a surface at `base_z`: a bottle, a book or a vase.
fn small_object(b: &mut Builder, x: f64, y: f64, base_z: f64, yaw: f64) {
    match b.rng.random_range(0..3) {
        0 => bottle(b, x, y, base_z),
        1 => {
            let f = b.begin("book", x, y, yaw, false);
            let c = b.pick(&FABRIC);
            b.part(f, bx(0.1, 0.04, 0.13), [0.0, 0.0, base_z + 0.13], c, Texture::Plain);
        }
        _ => {
            let f = b.begin("vase", x, y, 0.0, false);
            let c = b.pick(&[[0.85, 0.85, 0.82], [0.20, 0.35, 0.60], [0.70, 0.35, 0.20]]);
            b.part(f, cyl(0.06, 0.1), [0.0, 0.0, base_z + 0.1], c, Texture::Plain);
        }
    }
}

/// Builds a cluttered room for `seed` ([`LayoutStyle::Clutter`]); the walls, doorways and robot
/// start are those of [`generate_layout`], and the middle of the room where the robot drives is
/// kept clear. The same seed always gives the same layout, bit for bit.
///
/// - far wall: a dining table with 2–4 chairs on each long side (4–8 in all, with chairs at the
///   ends when there is room), pushed in under the top, neighbours 1–9 cm apart; those on the
///   far side are half hidden behind the table; a bottle on the table;
/// - the left wall (beyond its doorway): a sofa with an armchair at each end, 0–5 cm apart,
///   a plant half hidden behind the far armchair;
/// - the right wall: two desks side by side (touching) with a monitor (`tv`) each and an office
///   chair pushed in, then two shelves side by side (touching) holding small objects;
/// - near wall: a TV on a cabinet, a plant in the corner.
pub fn generate_clutter(seed: u64) -> Layout {
    let Room { mut b, d, h, doorways } = room(seed);
    b.rng.set_stream(2);
    let w = b.w;
    let mirror = b.mirror;

    // Dining set against the far wall.
    let per_side: usize = b.rng.random_range(2..=4);
    let gap = b.rng.random_range(0.01..0.09);
    let pitch = 0.44 + gap;
    let half_len = 0.5 * per_side as f64 * pitch + 0.05;
    let ends = per_side < 4 && b.rng.random_bool(0.6);
    let ty = d - 1.35 + b.j(0.05);
    let tx = 0.5 * w + b.j(0.15);
    let half_depth = 0.45;
    let f = b.begin("table", tx, ty, 0.0, false);
    let wood = b.pick(&WOOD);
    b.part(f, bx(half_len, half_depth, 0.02), [0.0, 0.0, 0.73], wood, Texture::Plain);
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        b.part(f, cyl(0.03, 0.355), [sx * (half_len - 0.06), sy * (half_depth - 0.06), 0.355], wood, Texture::Plain);
    }
    let chair_c = b.pick(&CHAIR);
    for side in [-1.0, 1.0] {
        for k in 0..per_side {
            let x = tx - 0.5 * (per_side as f64 - 1.0) * pitch + k as f64 * pitch;
            // Pushed in: the seat's front 8–16 cm under the top.
            let push = b.rng.random_range(0.08..0.16);
            let y = ty + side * (half_depth + 0.22 - push);
            let yaw = if side < 0.0 { FRAC_PI_2 } else { -FRAC_PI_2 };
            let jx = b.j(0.01);
            dining_chair(&mut b, x + jx, y, yaw, chair_c);
        }
    }
    if ends {
        for side in [-1.0, 1.0] {
            let push = b.rng.random_range(0.05..0.12);
            let x = tx + side * (half_len + 0.22 - push);
            let yaw = if side < 0.0 { 0.0 } else { PI };
            let jy = b.j(0.03);
            dining_chair(&mut b, x, ty + jy, yaw, chair_c);
        }
    }
    let (jx, jy) = (b.j(0.3), b.j(0.15));
    bottle(&mut b, tx + jx, ty + jy, 0.75);

    // Sofa with an armchair at each end along the left wall, beyond the doorway.
    let fabric = b.pick(&FABRIC);
    let sofa_half = 0.8;
    let g1 = b.rng.random_range(0.0..0.05);
    let g2 = b.rng.random_range(0.0..0.05);
    let y0 = 2.05 + b.j(0.03);
    let arm1_y = y0 + 0.4;
    let sofa_y = arm1_y + 0.4 + g1 + sofa_half;
    let arm2_y = sofa_y + sofa_half + g2 + 0.4;
    let f = b.begin("sofa", 0.5, sofa_y, 0.0, true);
    let weave = Texture::Speckle { cell_m: 0.03 };
    b.part(f, bx(0.45, sofa_half, 0.21), [0.0, 0.0, 0.21], fabric, weave);
    b.part(f, bx(0.1, sofa_half, 0.225), [-0.35, 0.0, 0.645], fabric, weave);
    for side in [sofa_half - 0.09, -(sofa_half - 0.09)] {
        b.part(f, bx(0.35, 0.09, 0.1), [0.1, side, 0.52], fabric, weave);
    }
    let arm_c = b.pick(&FABRIC);
    let (ja, jb) = (b.j(0.05), b.j(0.05));
    armchair(&mut b, 0.45, arm1_y, ja, arm_c);
    armchair(&mut b, 0.45, arm2_y, jb, arm_c);
    // Behind the far armchair (from the room), against the far wall: half hidden.
    if arm2_y + 0.4 + 0.62 < d {
        plant(&mut b, 0.3, d - 0.3);
    }
    lamp(&mut b, w - 0.3, d - 0.3, 0.0, true);

    // Desks side by side (touching) with monitors and office chairs, right wall, near end.
    let desk_c = b.pick(&WOOD);
    let chair2_c = b.pick(&CHAIR);
    let desk_half = 0.6;
    for k in 0..2 {
        let y = 0.45 + desk_half + k as f64 * 2.0 * desk_half;
        let f = b.begin("desk", w - 0.32, y, PI, true);
        b.part(f, bx(0.3, desk_half, 0.02), [0.0, 0.0, 0.74], desk_c, Texture::Plain);
        for (lx, ly) in [(0.26, 1.0), (0.26, -1.0), (-0.26, 1.0), (-0.26, -1.0)] {
            b.part(f, bx(0.02, 0.02, 0.36), [lx, ly * (desk_half - 0.03), 0.36], desk_c, Texture::Plain);
        }
        let my = y + b.j(0.2);
        let f = b.begin("tv", w - 0.45, my, PI, true);
        b.part(f, bx(0.08, 0.12, 0.01), [0.0, 0.0, 0.77], [0.1, 0.1, 0.1], Texture::Plain);
        b.part(f, bx(0.02, 0.3, 0.18), [0.0, 0.0, 0.99], [0.05, 0.05, 0.07], Texture::Plain);
        let push = b.rng.random_range(0.05..0.15);
        let jy = b.j(0.1);
        office_chair(&mut b, w - 0.62 - 0.24 + push, y + jy, 0.0, chair2_c);
    }

    // Shelves side by side (touching) holding small objects, right wall, far end.
    let shelf_half = 0.45;
    let first_y = 0.45 + 4.0 * desk_half + 0.25 + shelf_half;
    for k in 0..2 {
        let y = first_y + k as f64 * 2.0 * shelf_half;
        if y + shelf_half > d - 0.05 {
            break;
        }
        let boards = wide_shelf(&mut b, w - 0.18, y, PI, shelf_half);
        for z in boards {
            let n: usize = b.rng.random_range(0..=2);
            for i in 0..n {
                let oy = y - shelf_half + 0.2 + (i as f64 + 0.5) * (2.0 * shelf_half - 0.4) / n as f64;
                let yaw = b.j(0.3);
                let (jx, jy) = (b.j(0.03), b.j(0.05));
                small_object(&mut b, w - 0.2 + jx, oy + jy, z, yaw);
            }
        }
    }

    // Near wall: a TV on a cabinet left of the door, a plant in the corner.
    let cx = 1.8 + b.j(0.1);
    let f = b.begin("cabinet", cx, 0.23, FRAC_PI_2, true);
    let cab = b.pick(&WOOD);
    b.part(f, bx(0.22, 0.7, 0.25), [0.0, 0.0, 0.25], cab, Texture::Plain);
    let f = b.begin("tv", cx, 0.2, FRAC_PI_2, true);
    b.part(f, bx(0.08, 0.15, 0.02), [0.0, 0.0, 0.52], [0.1, 0.1, 0.1], Texture::Plain);
    b.part(f, bx(0.03, 0.5, 0.3), [0.0, 0.0, 0.85], [0.05, 0.05, 0.07], Texture::Plain);
    plant(&mut b, 0.35, 0.35);

    let [sx, sy] = b.map_xy(w * 0.5, 0.95);
    Layout {
        seed,
        room_size_m: [w, d],
        wall_height_m: h,
        mirrored: mirror,
        parts: b.parts,
        objects: b.objects,
        doorways,
        start_xy_yaw: [sx, sy, FRAC_PI_2],
    }
}

impl Layout {
    /// Axis-aligned box of an object (union of its parts), m: (min, max).
    pub fn object_aabb_m(&self, object: &LayoutObject) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &i in &object.parts {
            if let Some(p) = self.parts.get(i) {
                let (a, b) = p.aabb_m();
                for k in 0..3 {
                    lo[k] = lo[k].min(a[k]);
                    hi[k] = hi[k].max(b[k]);
                }
            }
        }
        (lo, hi)
    }

    /// Floor footprints of everything a ground robot bumps into, m: (min xy, max xy) each.
    pub fn obstacles_xy_m(&self) -> Vec<[[f64; 2]; 2]> {
        self.parts
            .iter()
            .filter(|p| p.obstacle)
            .map(|p| {
                let (a, b) = p.aabb_m();
                [[a[0], a[1]], [b[0], b[1]]]
            })
            .collect()
    }
}
