//! Plots and text for unigesture's figures: line plots as PNG (one line per named series,
//! linear or logarithmic y axis, labelled axes and a legend) and bitmap text on any `tiny-skia`
//! pixmap. Text uses the public-domain 8×8 bitmap font of `font8x8`, so no system fonts are
//! needed.

use std::path::Path;

use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// One curve.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points; non-positive or non-finite y are skipped on the log scale.
    pub points: Vec<(f64, f64)>,
}

const W: u32 = 900;
const H: u32 = 520;
const LEFT: f32 = 80.0;
const RIGHT: f32 = 170.0;
const TOP: f32 = 40.0;
const BOTTOM: f32 = 50.0;
const COLORS: [(u8, u8, u8); 8] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
];

fn text(pixmap: &mut Pixmap, s: &str, x: f32, y: f32, scale: u32) {
    draw_text(pixmap, s, x, y, scale, (0, 0, 0));
}

/// Draws `s` with its top-left corner at (x, y) in the 8×8 bitmap font, each font pixel
/// `scale`×`scale` screen pixels; characters outside ASCII draw as blanks.
pub fn draw_text(pixmap: &mut Pixmap, s: &str, x: f32, y: f32, scale: u32, rgb: (u8, u8, u8)) {
    let Some(black) = tiny_skia::PremultipliedColorU8::from_rgba(rgb.0, rgb.1, rgb.2, 255) else { return };
    let width = pixmap.width() as i64;
    let height = pixmap.height() as i64;
    let pixels = pixmap.pixels_mut();
    for (i, ch) in s.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY.get(ch as usize).copied().unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let px = x as i64 + (i as i64 * 8 + col as i64) * scale as i64 + dx as i64;
                        let py = y as i64 + row as i64 * scale as i64 + dy as i64;
                        if (0..width).contains(&px) && (0..height).contains(&py) {
                            pixels[(py * width + px) as usize] = black;
                        }
                    }
                }
            }
        }
    }
}

fn line(pixmap: &mut Pixmap, pts: &[(f32, f32)], rgb: (u8, u8, u8), width: f32) {
    let mut pb = PathBuilder::new();
    for (i, &(x, y)) in pts.iter().enumerate() {
        if i == 0 { pb.move_to(x, y) } else { pb.line_to(x, y) }
    }
    let Some(path) = pb.finish() else { return };
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb.0, rgb.1, rgb.2, 255);
    paint.anti_alias = true;
    pixmap.stroke_path(&path, &paint, &Stroke { width, ..Stroke::default() }, Transform::identity(), None);
}

fn short(v: f64) -> String {
    if v.abs() >= 1e4 || (v != 0.0 && v.abs() < 1e-2) { format!("{v:.0e}") } else { format!("{v}") }
}

/// Draws the series into a PNG at `path` (written atomically) on a logarithmic y axis.
pub fn plot_losses(path: &Path, title: &str, xlabel: &str, series: &[Series]) -> Result<(), String> {
    plot_lines(path, title, xlabel, series, true)
}

/// Draws the series into a PNG at `path` (written atomically), on a logarithmic y axis with
/// `log_y` (non-positive values skipped) or a linear one from 0.
pub fn plot_lines(path: &Path, title: &str, xlabel: &str, series: &[Series], log_y: bool) -> Result<(), String> {
    let mut pixmap = Pixmap::new(W, H).ok_or("cannot allocate the image")?;
    pixmap.fill(Color::WHITE);
    let shown = |y: f64| y.is_finite() && (!log_y || y > 0.0);
    let ty = |y: f64| if log_y { y.log10() } else { y };
    let pts: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().copied()).filter(|(_, y)| shown(*y)).collect();
    let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), (x, _)| (a.min(*x), b.max(*x)));
    let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), (_, y)| (a.min(ty(*y)), b.max(ty(*y))));
    let (x0, x1) = if pts.is_empty() {
        (0.0, 1.0)
    } else if x1 > x0 {
        (x0, x1)
    } else {
        (x0, x0 + 1.0)
    };
    let (y0, y1) = match (pts.is_empty(), log_y) {
        (true, _) => (0.0, 1.0),
        (false, true) => (y0.floor(), y1.ceil().max(y0.floor() + 1.0)),
        (false, false) => (0.0, if y1 > 0.0 { y1 * 1.05 } else { 1.0 }),
    };
    let (pw, ph) = (W as f32 - LEFT - RIGHT, H as f32 - TOP - BOTTOM);
    let sx = |x: f64| LEFT + ((x - x0) / (x1 - x0)) as f32 * pw;
    let sy = |ly: f64| TOP + ph - ((ly - y0) / (y1 - y0)) as f32 * ph;
    // Grid and labels at powers of ten, or at fifths of a linear axis.
    let ticks: Vec<f64> = if log_y {
        (0..=((y1 - y0).round() as usize)).map(|k| y0 + k as f64).collect()
    } else {
        (0..=5).map(|k| y0 + (y1 - y0) * k as f64 / 5.0).collect()
    };
    for tick in ticks {
        line(&mut pixmap, &[(LEFT, sy(tick)), (LEFT + pw, sy(tick))], (225, 225, 225), 1.0);
        let label = if log_y { short(10f64.powf(tick)) } else { format!("{tick:.3}") };
        text(&mut pixmap, &label, 8.0, sy(tick) - 4.0, 1);
    }
    for k in 0..=5 {
        let x = x0 + (x1 - x0) * k as f64 / 5.0;
        line(&mut pixmap, &[(sx(x), TOP + ph), (sx(x), TOP + ph + 5.0)], (0, 0, 0), 1.0);
        text(&mut pixmap, &short(x.round()), sx(x) - 12.0, TOP + ph + 10.0, 1);
    }
    line(&mut pixmap, &[(LEFT, TOP), (LEFT, TOP + ph), (LEFT + pw, TOP + ph)], (0, 0, 0), 1.5);
    text(&mut pixmap, title, LEFT, 12.0, 2);
    text(&mut pixmap, xlabel, LEFT + pw / 2.0 - 20.0, H as f32 - 18.0, 1);
    for (i, s) in series.iter().enumerate() {
        let rgb = COLORS[i % COLORS.len()];
        let curve: Vec<(f32, f32)> =
            s.points.iter().filter(|(_, y)| shown(*y)).map(|&(x, y)| (sx(x), sy(ty(y)))).collect();
        line(&mut pixmap, &curve, rgb, 1.5);
        let ly = TOP + 10.0 + 18.0 * i as f32;
        line(&mut pixmap, &[(W as f32 - RIGHT + 15.0, ly + 4.0), (W as f32 - RIGHT + 40.0, ly + 4.0)], rgb, 3.0);
        text(&mut pixmap, &s.name, W as f32 - RIGHT + 46.0, ly, 1);
    }
    let png = pixmap.encode_png().map_err(|e| e.to_string())?;
    ug_motion::fsutil::write_atomic(path, |w| w.write_all(&png)).map_err(|e| format!("{}: {e}", path.display()))
}
