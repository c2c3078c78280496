//! PNG of the speed histograms (each method against the ground truth).

use std::path::Path;

use ug_plot::{Series, plot_lines};

use crate::hellinger::{BINS, WIDTH};
use crate::suite::SuiteResult;

/// Bins merged per plotted point: 20 × 0.05 = 1 cm/s.
const MERGE: usize = 20;

fn series(name: &str, curve: &[f64]) -> Series {
    let points = (0..BINS / MERGE)
        .map(|k| {
            let mass: f64 = curve[k * MERGE..(k + 1) * MERGE].iter().sum();
            ((k as f64 + 0.5) * MERGE as f64 * WIDTH, mass)
        })
        .collect();
    Series { name: name.to_string(), points }
}

/// Writes the normalised speed histograms of the ground truth and every method (1 cm/s bins).
pub fn write_histograms(path: &Path, result: &SuiteResult) -> Result<(), crate::EvalError> {
    let mut all = vec![series("ground truth", &result.ground_truth.histogram)];
    all.extend(result.methods.iter().map(|m| series(&m.name, &m.histogram)));
    let what = match result.protocol {
        crate::Protocol::Paper => "wrist speed",
        crate::Protocol::Compat => "speed (reference columns)",
    };
    plot_lines(path, &format!("{what} histogram ({} protocol)", result.protocol.name()), "cm/s", &all, false)
        .map_err(crate::EvalError::Input)
}
