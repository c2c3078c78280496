//! The paper's tables (Table 1/2 columns and Table 3/4 columns) as terminal text and Markdown,
//! plus CSV and JSON of every figure.

use std::fmt::Write as _;

use crate::suite::{Figure, MethodScores, SuiteResult};

fn num(v: f64) -> String {
    if !v.is_finite() {
        "—".into()
    } else if v.abs() >= 1000.0 {
        format!("{v:.2}")
    } else if v.abs() >= 10.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.4}")
    }
}

/// "value ± std [lo, hi]".
pub fn cell(f: Option<&Figure>) -> String {
    let Some(f) = f else { return "—".into() };
    let mut s = num(f.value);
    if let Some(sd) = f.std {
        let _ = write!(s, " ± {}", num(sd));
    }
    if let Some([lo, hi]) = f.ci {
        let _ = write!(s, " [{}, {}]", num(lo), num(hi));
    }
    s
}

fn rows(r: &SuiteResult) -> Vec<&MethodScores> {
    std::iter::once(&r.ground_truth).chain(&r.methods).collect()
}

/// The two tables as rows of cells: (header, rows).
pub fn tables(r: &SuiteResult) -> [(Vec<&'static str>, Vec<Vec<String>>); 2] {
    let t1 = rows(r)
        .iter()
        .map(|m| {
            vec![
                m.name.clone(),
                cell(Some(&m.global_cca)),
                cell(Some(&m.cca_per_sequence)),
                cell(m.fgd.as_ref()),
                cell(Some(&m.diversity)),
            ]
        })
        .collect();
    let t3 = rows(r)
        .iter()
        .map(|m| {
            vec![
                m.name.clone(),
                cell(Some(&m.jerk)),
                cell(Some(&m.acceleration)),
                cell(Some(&m.hellinger)),
                cell(m.beat_align.as_ref()),
                cell(Some(&m.foot_skating)),
            ]
        })
        .collect();
    [
        (vec!["name", "global CCA", "CCA per sequence", "FGD ↓", "Diversity ↑"], t1),
        (vec!["name", "average jerk", "average acceleration", "Hellinger ↓", "BA ↑", "foot skating (cm/s)"], t3),
    ]
}

fn settings(r: &SuiteResult) -> String {
    let fps = r.protocol.speed_fps();
    format!(
        "{} sequences, {} frames ({:.1} min at 30 fps), {} joints; protocol '{}': jerk ×{fps}³, acceleration ×{fps}², speeds ×{fps}{}",
        r.sequences,
        r.frames,
        r.frames as f64 / 1800.0,
        r.joints,
        r.protocol.name(),
        if r.bootstrap > 0 {
            format!("; 95% intervals from {} bootstrap resamples", r.bootstrap)
        } else {
            String::new()
        }
    )
}

/// Aligned plain-text tables for the terminal.
pub fn text(r: &SuiteResult) -> String {
    let mut out = String::new();
    for (header, body) in tables(r) {
        let width: Vec<usize> = (0..header.len())
            .map(|c| {
                body.iter().map(|row| row[c].chars().count()).chain([header[c].chars().count()]).max().unwrap_or(0)
            })
            .collect();
        let line = |cells: Vec<String>| -> String {
            cells.iter().enumerate().map(|(c, s)| format!("{s:<w$}", w = width[c])).collect::<Vec<_>>().join("  ")
        };
        let _ = writeln!(out, "{}", line(header.iter().map(|s| s.to_string()).collect()));
        let _ = writeln!(out, "{}", width.iter().map(|w| "-".repeat(*w)).collect::<Vec<_>>().join("  "));
        for row in body {
            let _ = writeln!(out, "{}", line(row));
        }
        out.push('\n');
    }
    let _ = writeln!(out, "{}", settings(r));
    for n in &r.notes {
        let _ = writeln!(out, "note: {n}");
    }
    out
}

/// The tables in Markdown.
pub fn markdown(r: &SuiteResult) -> String {
    let mut out = String::from("# Evaluation\n\n");
    let _ = writeln!(out, "{}.\n", settings(r));
    for (header, body) in tables(r) {
        let _ = writeln!(out, "| {} |", header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
        for row in body {
            let _ = writeln!(out, "| {} |", row.join(" | "));
        }
        out.push('\n');
    }
    for n in &r.notes {
        let _ = writeln!(out, "- {n}");
    }
    out
}

/// One CSV row per method; each figure as value, std, ci_low, ci_high (empty where absent).
pub fn csv(r: &SuiteResult) -> String {
    let metrics = [
        "global_cca",
        "cca_per_sequence",
        "fgd",
        "diversity",
        "jerk",
        "acceleration",
        "hellinger",
        "beat_align",
        "foot_skating",
    ];
    let mut out = String::from("name");
    for m in metrics {
        let _ = write!(out, ",{m},{m}_std,{m}_ci_low,{m}_ci_high");
    }
    out.push('\n');
    for m in rows(r) {
        let figures = [
            Some(&m.global_cca),
            Some(&m.cca_per_sequence),
            m.fgd.as_ref(),
            Some(&m.diversity),
            Some(&m.jerk),
            Some(&m.acceleration),
            Some(&m.hellinger),
            m.beat_align.as_ref(),
            Some(&m.foot_skating),
        ];
        out.push_str(&m.name.replace(',', ";"));
        for f in figures {
            let v = |x: Option<f64>| x.filter(|v| v.is_finite()).map_or(String::new(), |v| format!("{v}"));
            match f {
                Some(f) => {
                    let _ = write!(
                        out,
                        ",{},{},{},{}",
                        v(Some(f.value)),
                        v(f.std),
                        v(f.ci.map(|c| c[0])),
                        v(f.ci.map(|c| c[1]))
                    );
                }
                None => out.push_str(",,,,"),
            }
        }
        out.push('\n');
    }
    out
}

/// Everything, as JSON.
pub fn json(r: &SuiteResult) -> Result<String, crate::EvalError> {
    serde_json::to_string_pretty(r).map_err(|e| crate::EvalError::Input(e.to_string()))
}
