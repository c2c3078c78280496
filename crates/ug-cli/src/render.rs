//! Stick-figure rendering of motions with tiny-skia: a fixed orthographic camera per panel, bones
//! as round-capped strokes painted back to front, left limbs blue, right limbs orange, a shadow
//! on the floor, and panels laid out in a grid.
//!
//! The camera of a panel never moves: it is fitted once to the bounding box of the whole motion
//! as seen from the camera, so the figure is centred and every frame fits inside the panel.

use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};
use ug_motion::Motion;

/// Height of a panel's title strip in pixels (0 without titles).
const TITLE: u32 = 22;
/// Fraction of the panel left empty on each side of the figure.
const MARGIN: f64 = 0.08;
/// Padding around the joints in cm (half a stroke and then some).
const PAD: f64 = 4.0;
/// Radius of the head disc and its height above the head joint, in cm.
const HEAD_RADIUS: f64 = 9.0;
const HEAD_LIFT: f64 = 6.0;

/// One motion to draw: its joints' world positions (cm, y up) per frame and its bones.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Positions per frame, `frames[t][joint]`.
    pub frames: Vec<Vec<[f64; 3]>>,
    /// (parent, child) joint pairs with non-zero length.
    pub bones: Vec<(usize, usize)>,
    /// −1 for left-side joints, 1 for right, 0 for the centre line.
    pub side: Vec<i8>,
    /// The head joint, drawn as a disc.
    pub head: Option<usize>,
    /// The panel title.
    pub label: String,
}

impl Figure {
    /// Positions of `motion` (already at the drawing rate) and its bones.
    pub fn of_motion(motion: &Motion, label: &str) -> Figure {
        let fk = motion.fk();
        let s = motion.skeleton();
        let frames =
            (0..fk.frames()).map(|t| fk.frame_positions(t).iter().map(|p| [p.x, p.y, p.z]).collect()).collect();
        let bones = (0..s.len())
            .filter_map(|j| s.parent(j).map(|p| (p, j)))
            .filter(|&(_, j)| s.joint(j).offset.norm() > 1e-6 || motion.translation_track(j).is_some())
            .collect();
        let side = (0..s.len())
            .map(|j| match ug_motion::profile_init::side_of_name(s.name(j)) {
                Some(true) => -1,
                Some(false) => 1,
                None => 0,
            })
            .collect();
        let head = s.find("Head").or_else(|| (0..s.len()).find(|&j| s.name(j).to_ascii_lowercase().contains("head")));
        Figure { frames, bones, side, head, label: label.to_string() }
    }

    /// The pose at frame `t`; the last pose after the end.
    fn pose(&self, t: usize) -> &[[f64; 3]] {
        &self.frames[t.min(self.frames.len().saturating_sub(1))]
    }
}

/// A fixed orthographic camera: turn by `yaw` about the vertical, then tilt down by `pitch`.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    yaw: f64,
    pitch: f64,
    /// Pixels per cm and the screen position of the view-space origin.
    scale: f64,
    offset: (f64, f64),
}

impl Camera {
    /// View-space coordinates (right, up, towards the viewer).
    fn view(&self, p: [f64; 3]) -> [f64; 3] {
        let (sy, cy) = self.yaw.to_radians().sin_cos();
        let x = cy * p[0] + sy * p[2];
        let z = -sy * p[0] + cy * p[2];
        let (sp, cp) = self.pitch.to_radians().sin_cos();
        [x, cp * p[1] - sp * z, sp * p[1] + cp * z]
    }

    /// Screen pixel of a world point and its depth (larger is nearer).
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let v = self.view(p);
        (self.offset.0 + self.scale * v[0], self.offset.1 - self.scale * v[1], v[2])
    }

    /// The camera that shows every frame of `figure` centred in a `width`×`height` area whose
    /// top-left corner is (x0, y0).
    pub fn fit(figure: &Figure, yaw: f64, pitch: f64, area: (f64, f64, f64, f64)) -> Camera {
        let (x0, y0, width, height) = area;
        let mut cam = Camera { yaw, pitch, scale: 1.0, offset: (0.0, 0.0) };
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for frame in &figure.frames {
            for &p in frame {
                let v = cam.view(p);
                for a in 0..2 {
                    lo[a] = lo[a].min(v[a]);
                    hi[a] = hi[a].max(v[a]);
                }
            }
        }
        if !lo[0].is_finite() {
            lo = [-1.0; 2];
            hi = [1.0; 2];
        }
        // Room for the stroke width and, above, the head disc.
        lo = [lo[0] - PAD, lo[1] - PAD];
        hi = [hi[0] + PAD, hi[1] + if figure.head.is_some() { HEAD_LIFT + HEAD_RADIUS } else { PAD }];
        let extent = [(hi[0] - lo[0]).max(1.0), (hi[1] - lo[1]).max(1.0)];
        let usable = (width * (1.0 - 2.0 * MARGIN), height * (1.0 - 2.0 * MARGIN));
        cam.scale = (usable.0 / extent[0]).min(usable.1 / extent[1]);
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        cam.offset = (x0 + width / 2.0 - cam.scale * centre[0], y0 + height / 2.0 + cam.scale * centre[1]);
        cam
    }
}

/// Panels of `width`×`height` pixels (title strip included) in `columns` columns.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Panel size in pixels.
    pub panel: (u32, u32),
    /// Columns of the grid.
    pub columns: usize,
    /// Whether panels carry titles.
    pub titles: bool,
    /// Camera heading in degrees.
    pub yaw: f64,
}

/// Renders frames of several figures laid out in a grid, each with its own fixed camera.
pub struct Renderer {
    figures: Vec<Figure>,
    cameras: Vec<Camera>,
    floors: Vec<f64>,
    layout: Layout,
    size: (u32, u32),
}

impl Renderer {
    /// Fits one camera per figure.
    pub fn new(figures: Vec<Figure>, layout: Layout) -> Renderer {
        let columns = layout.columns.max(1);
        let rows = figures.len().div_ceil(columns).max(1);
        let (pw, ph) = layout.panel;
        let title = if layout.titles { TITLE } else { 0 };
        let cameras = figures
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let (c, r) = ((i % columns) as f64, (i / columns) as f64);
                let area = (c * pw as f64, r * ph as f64 + title as f64, pw as f64, (ph - title) as f64);
                Camera::fit(f, layout.yaw, 10.0, area)
            })
            .collect();
        let floors = figures
            .iter()
            .map(|f| f.frames.iter().flatten().map(|p| p[1]).fold(f64::INFINITY, f64::min))
            .map(|y| if y.is_finite() { y } else { 0.0 })
            .collect();
        let size = (pw * columns.min(figures.len().max(1)) as u32, ph * rows as u32);
        Renderer { figures, cameras, floors, layout, size }
    }

    /// Image size in pixels.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// Frames of the longest figure.
    pub fn frames(&self) -> usize {
        self.figures.iter().map(|f| f.frames.len()).max().unwrap_or(0)
    }

    /// The camera of figure `i`.
    #[cfg(test)]
    pub fn camera(&self, i: usize) -> Camera {
        self.cameras[i]
    }

    /// Draws frame `t` of every figure.
    pub fn draw(&self, t: usize) -> anyhow::Result<Pixmap> {
        let (w, h) = self.size;
        let mut pixmap = Pixmap::new(w, h).ok_or_else(|| anyhow::anyhow!("cannot make a {w}×{h} image"))?;
        pixmap.fill(Color::from_rgba8(246, 246, 243, 255));
        let columns = self.layout.columns.max(1);
        let (pw, ph) = self.layout.panel;
        for (i, figure) in self.figures.iter().enumerate() {
            let (x0, y0) = ((i % columns) as u32 * pw, (i / columns) as u32 * ph);
            if i % columns > 0 {
                fill_rect(&mut pixmap, x0 as f32, y0 as f32, 1.0, ph as f32, (210, 210, 205));
            }
            if i >= columns {
                fill_rect(&mut pixmap, x0 as f32, y0 as f32, pw as f32, 1.0, (210, 210, 205));
            }
            self.draw_figure(&mut pixmap, i, figure.pose(t));
            if self.layout.titles {
                let mut label: String = figure.label.chars().filter(char::is_ascii).collect();
                let max_chars = (pw as usize / 8).saturating_sub(2);
                if label.len() > max_chars {
                    label = format!("{}~", &label[..max_chars.saturating_sub(1)]);
                }
                let x = x0 as f32 + (pw as f32 - 8.0 * label.len() as f32) / 2.0;
                ug_plot::draw_text(&mut pixmap, &label, x, y0 as f32 + 7.0, 1, (60, 60, 60));
            }
        }
        Ok(pixmap)
    }

    /// A soft shadow under the root, on the floor plane.
    fn draw_shadow(&self, pixmap: &mut Pixmap, i: usize, pose: &[[f64; 3]]) {
        let (cam, floor) = (&self.cameras[i], self.floors[i]);
        let Some(root) = pose.first() else { return };
        let (cx, cy, _) = cam.project([root[0], floor, root[2]]);
        let r = (18.0 * cam.scale) as f32;
        let mut pb = PathBuilder::new();
        if let Some(oval) = Rect::from_xywh(cx as f32 - r, cy as f32 - r * 0.22, 2.0 * r, 0.44 * r) {
            pb.push_oval(oval);
        }
        if let Some(path) = pb.finish() {
            let mut paint = Paint::default();
            paint.set_color_rgba8(0, 0, 0, 40);
            paint.anti_alias = true;
            pixmap.fill_path(&path, &paint, FillRule::Winding, Transform::identity(), None);
        }
    }

    fn draw_figure(&self, pixmap: &mut Pixmap, i: usize, pose: &[[f64; 3]]) {
        let figure = &self.figures[i];
        let cam = &self.cameras[i];
        self.draw_shadow(pixmap, i, pose);
        let width = (3.2 * cam.scale).max(2.0) as f32;
        let mut bones: Vec<(f64, usize, usize)> = figure
            .bones
            .iter()
            .map(|&(a, b)| ((cam.project(pose[a]).2 + cam.project(pose[b]).2) / 2.0, a, b))
            .collect();
        bones.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (near, far) = bones.iter().fold((f64::NEG_INFINITY, f64::INFINITY), |(n, f), b| (n.max(b.0), f.min(b.0)));
        for &(depth, a, b) in &bones {
            // Nearer bones are darker.
            let shade = if near > far { ((near - depth) / (near - far)) as f32 } else { 0.0 };
            let base = match figure.side[b] {
                -1 => (46.0, 104.0, 178.0),
                1 => (222.0, 122.0, 38.0),
                _ => (72.0, 72.0, 78.0),
            };
            let mix = |c: f32| (c + (235.0 - c) * 0.3 * shade) as u8;
            let (pa, pb_) = (cam.project(pose[a]), cam.project(pose[b]));
            let mut pb = PathBuilder::new();
            pb.move_to(pa.0 as f32, pa.1 as f32);
            pb.line_to(pb_.0 as f32, pb_.1 as f32);
            if let Some(path) = pb.finish() {
                let mut paint = Paint::default();
                paint.set_color_rgba8(mix(base.0), mix(base.1), mix(base.2), 255);
                paint.anti_alias = true;
                let stroke = Stroke { width, line_cap: tiny_skia::LineCap::Round, ..Stroke::default() };
                pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
            }
        }
        if let Some(head) = figure.head {
            let (x, y, _) = cam.project(pose[head]);
            let r = (HEAD_RADIUS * cam.scale).max(3.0) as f32;
            // The disc sits above the head joint, like a skull on the neck.
            let lift = (cam.scale * HEAD_LIFT) as f32;
            if let Some(path) = PathBuilder::from_circle(x as f32, y as f32 - lift, r) {
                let mut paint = Paint::default();
                paint.set_color_rgba8(72, 72, 78, 255);
                paint.anti_alias = true;
                pixmap.fill_path(&path, &paint, FillRule::Winding, Transform::identity(), None);
            }
        }
    }
}

fn fill_rect(pixmap: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, rgb: (u8, u8, u8)) {
    if let Some(rect) = Rect::from_xywh(x, y, w, h) {
        let mut paint = Paint::default();
        paint.set_color_rgba8(rgb.0, rgb.1, rgb.2, 255);
        pixmap.fill_rect(rect, &paint, Transform::identity(), None);
    }
}

/// RGBA bytes of a pixmap, un-premultiplied (the figure is opaque, so this is a copy).
pub fn rgba(pixmap: &Pixmap) -> Vec<u8> {
    pixmap
        .pixels()
        .iter()
        .flat_map(|p| {
            let c = p.demultiply();
            [c.red(), c.green(), c.blue(), c.alpha()]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ug_motion::ProfileSet;

    fn rest_figure() -> Figure {
        let profile = ProfileSet::builtin().get("trinity").cloned().unwrap_or_else(|| panic!("trinity profile"));
        let skeleton = profile.rest_skeleton().unwrap_or_else(|| panic!("rest skeleton"));
        let motion = Motion::rest_pose(skeleton, 1, 1.0 / 30.0).unwrap_or_else(|e| panic!("{e}"));
        Figure::of_motion(&motion, "rest")
    }

    #[test]
    fn limbs_take_their_side_from_every_usual_naming_scheme() {
        let trinity = rest_figure();
        let toon = ug_motion::Profile::from_file(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/profiles/toon16.toml"),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let skeleton = toon.rest_skeleton().unwrap_or_else(|| panic!("rest skeleton"));
        let names: Vec<String> = (0..skeleton.len()).map(|j| skeleton.name(j).to_string()).collect();
        let toon =
            Figure::of_motion(&Motion::rest_pose(skeleton, 1, 1.0 / 30.0).unwrap_or_else(|e| panic!("{e}")), "toon16");
        for (figure, left, right, centre) in [(&trinity, 9, 9, 8), (&toon, 6, 6, 4)] {
            let count = |side: i8| figure.side.iter().filter(|&&s| s == side).count();
            assert_eq!((count(-1), count(1), count(0)), (left, right, centre), "{}: {:?}", figure.label, figure.side);
        }
        let side = |name: &str| toon.side[names.iter().position(|n| n == name).unwrap_or_else(|| panic!("{name}"))];
        assert_eq!((side("Wrist.L"), side("Thigh.R"), side("Chest")), (-1, 1, 0));
    }

    #[test]
    fn the_rest_pose_is_centred_and_inside() {
        let layout = Layout { panel: (320, 400), columns: 1, titles: false, yaw: 0.0 };
        let r = Renderer::new(vec![rest_figure()], layout);
        let pixmap = r.draw(0).unwrap();
        // The drawn pixels' bounding box: everything darker than the background.
        let (w, h) = (pixmap.width() as usize, pixmap.height() as usize);
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for (k, p) in pixmap.pixels().iter().enumerate() {
            let distance = (i32::from(p.red()) - 246).abs()
                + (i32::from(p.green()) - 246).abs()
                + (i32::from(p.blue()) - 243).abs();
            if distance > 24 {
                let (x, y) = (k % w, k / w);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
        }
        assert!(x0 > 2 && y0 > 2 && x1 < w - 3 && y1 < h - 3, "{x0},{y0}–{x1},{y1} in {w}×{h}");
        let (cx, cy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
        assert!((cx - w as f64 / 2.0).abs() < 0.03 * w as f64, "centre x {cx}");
        assert!((cy - h as f64 / 2.0).abs() < 0.05 * h as f64, "centre y {cy}");
        // A T-pose is wide: the arms span most of the usable width.
        assert!((x1 - x0) as f64 > 0.7 * w as f64, "{x0}–{x1}");
    }

    #[test]
    fn grid_panels_and_labels() {
        let layout = Layout { panel: (200, 240), columns: 2, titles: true, yaw: 30.0 };
        let r = Renderer::new(vec![rest_figure(), rest_figure(), rest_figure()], layout);
        assert_eq!(r.size(), (400, 480));
        let cam = r.camera(2);
        // The third figure sits in the second row's first panel.
        let (x, y, _) = cam.project([0.0, 92.0, 0.0]);
        assert!(x < 200.0 && y > 240.0, "{x},{y}");
        let img = rgba(&r.draw(0).unwrap());
        assert_eq!(img.len(), 400 * 480 * 4);
    }
}
