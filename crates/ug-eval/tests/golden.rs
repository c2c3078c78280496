//! ug-eval's metrics against the independent numpy/scipy/scikit-learn implementation in
//! `scripts/golden_metrics.py`, whose inputs and outputs are committed in `golden/metrics.json`.
//! Tolerances: 1e-9 relative unless stated (the inputs are rounded to 1e-6 before both sides
//! compute, so only floating-point ordering differs).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use serde_json::Value;
use ug_eval::cca::{Moments, pair_cca};
use ug_eval::{Positions, Protocol, beat, frechet, hellinger, kinetic, load, skating, smoothness};

fn golden() -> Value {
    serde_json::from_str(include_str!("golden/metrics.json")).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn sequences(g: &Value, key: &str) -> Vec<Positions> {
    let names: Vec<String> = g["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap().to_string()).collect();
    g[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|seq| {
            let data = seq.as_array().unwrap().iter().flat_map(|f| f.as_array().unwrap()).flat_map(floats).collect();
            Positions::new(30.0, names.clone(), data)
        })
        .collect()
}

fn close(got: f64, want: f64, rel: f64, what: &str) {
    assert!((got - want).abs() <= rel * want.abs().max(1.0), "{what}: got {got}, want {want}");
}

#[test]
fn cca_matches_closed_form_and_sklearn() {
    let g = golden();
    let (pred, gt) = (sequences(&g, "pred"), sequences(&g, "gt"));
    for (i, (p, t)) in pred.iter().zip(&gt).enumerate() {
        close(pair_cca(p, t), floats(&g["cca_pair_closed"])[i], 1e-9, "pair CCA");
        let (wp, wt) = (load::select_joints(p, &[3, 5]), load::select_joints(t, &[3, 5]));
        close(pair_cca(&wp, &wt), floats(&g["cca_wrists_closed"])[i], 1e-9, "wrist CCA (closed form)");
        // scikit-learn's iterative solver agrees to about 1e-11 here; allow 1e-8 (SPEC T12).
        close(pair_cca(&wp, &wt), floats(&g["cca_wrists_sklearn"])[i], 1e-8, "wrist CCA (sklearn)");
    }
    let refs: Vec<(&Positions, &Positions)> = pred.iter().zip(&gt).collect();
    close(ug_eval::cca::global_cca(&refs), g["cca_global_closed"].as_f64().unwrap(), 1e-9, "global CCA");
    let m: Vec<Moments> = refs.iter().map(|(p, t)| Moments::of_pair(p, t)).collect();
    assert!(Moments::merge(&m).unwrap().n as usize == gt.iter().map(Positions::frames).sum::<usize>());
}

#[test]
fn frechet_distance_matches_scipy_sqrtm() {
    let g = golden();
    let rows = |k: &str| -> Vec<Vec<f64>> { g[k].as_array().unwrap().iter().map(floats).collect() };
    let fd = frechet::frechet_of_features(&rows("features_a"), &rows("features_b"));
    close(fd, g["frechet"].as_f64().unwrap(), 1e-9, "Fréchet distance");
}

#[test]
fn kinetic_features_and_diversity_match_the_bailando_loops() {
    let g = golden();
    let (pred, gt) = (sequences(&g, "pred"), sequences(&g, "gt"));
    for (protocol, name) in [(Protocol::Paper, "paper"), (Protocol::Compat, "compat")] {
        let kp: Vec<Vec<f64>> = pred.iter().map(|p| kinetic::kinetic_features(p, protocol)).collect();
        let kg: Vec<Vec<f64>> = gt.iter().map(|p| kinetic::kinetic_features(p, protocol)).collect();
        for (got, want) in kp.iter().zip(g[format!("kinetic_{name}")].as_array().unwrap()) {
            for (a, b) in got.iter().zip(floats(want)) {
                close(*a, b, 1e-9, "kinetic feature");
            }
        }
        let (mean, std) = kinetic::normaliser(&kg);
        close(
            kinetic::diversity(&kp, (&mean, &std)),
            g[format!("diversity_{name}")].as_f64().unwrap(),
            1e-9,
            "diversity",
        );
        close(
            kinetic::diversity(&kg, (&mean, &std)),
            g[format!("diversity_gt_{name}")].as_f64().unwrap(),
            1e-9,
            "GT diversity",
        );
    }
}

#[test]
fn jerk_and_acceleration_match_numpy_diff() {
    let g = golden();
    let pred = sequences(&g, "pred");
    for fps in [30.0, 20.0] {
        for (i, p) in pred.iter().enumerate() {
            close(smoothness::average_jerk(p, fps), floats(&g[format!("jerk_{fps}")])[i], 1e-9, "jerk");
            close(
                smoothness::average_acceleration(p, fps),
                floats(&g[format!("acceleration_{fps}")])[i],
                1e-9,
                "acceleration",
            );
        }
    }
}

fn summed(seqs: &[Positions], protocol: Protocol) -> Vec<f64> {
    let tables: Vec<Vec<Vec<f64>>> =
        seqs.iter().map(|p| hellinger::joint_histograms(p, protocol.speed_fps())).collect();
    let mut total = tables[0].clone();
    for t in &tables[1..] {
        total.iter_mut().zip(t).for_each(|(a, b)| a.iter_mut().zip(b).for_each(|(x, y)| *x += y));
    }
    match protocol {
        Protocol::Paper => (0..hellinger::BINS).map(|b| total[3][b] + total[5][b]).collect(),
        Protocol::Compat => hellinger::compat_curve(&total).unwrap(),
    }
}

#[test]
fn histograms_and_hellinger_match_numpy_histogram() {
    let g = golden();
    let (pred, gt) = (sequences(&g, "pred"), sequences(&g, "gt"));
    for (protocol, name) in [(Protocol::Paper, "paper"), (Protocol::Compat, "compat")] {
        let (cp, cg) = (summed(&pred, protocol), summed(&gt, protocol));
        let want = floats(&g[format!("histogram_{name}_pred")]);
        for (a, b) in hellinger::normalised(&cp).iter().zip(&want) {
            assert!((a - b).abs() < 1e-12, "{name} histogram");
        }
        close(hellinger::hellinger(&cp, &cg), g[format!("hellinger_{name}")].as_f64().unwrap(), 1e-9, "Hellinger");
        // The per-sequence paper curve sums to the same thing.
        if protocol == Protocol::Paper {
            let mut s = vec![0.0; hellinger::BINS];
            for p in &pred {
                s.iter_mut().zip(hellinger::curve(p, protocol).unwrap()).for_each(|(a, b)| *a += b);
            }
            assert_eq!(s, cp);
        }
    }
}

#[test]
fn motion_beats_and_beat_align_match_scipy() {
    let g = golden();
    let pred = sequences(&g, "pred");
    for (i, p) in pred.iter().enumerate() {
        let want: Vec<usize> =
            g["motion_beats"][i].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        let beats = beat::motion_beats(p);
        assert_eq!(beats, want, "sequence {i}");
        let onsets: Vec<usize> =
            g["onsets"][i].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        for (protocol, name) in [(Protocol::Paper, "paper"), (Protocol::Compat, "compat")] {
            let ba = beat::beat_align(&beat::audio_beats(&onsets, protocol), &beats).unwrap();
            close(ba, floats(&g[format!("beat_align_{name}")])[i], 1e-12, "beat align");
        }
    }
}

#[test]
fn foot_skating_matches_numpy() {
    let g = golden();
    for (i, p) in sequences(&g, "pred").iter().enumerate() {
        let feet = skating::foot_joints(p);
        assert_eq!(feet, vec![6, 7]);
        close(skating::foot_skating(p, &feet, 30.0).speed, floats(&g["skating"])[i], 1e-9, "skating");
    }
}
