//! The real ZEGGS take and its classical retarget to the Trinity skeleton, prepared as a
//! two-skeleton corpus (skipped with a message when `../shared/data` is absent).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
use ug_data::representation::positions_from_edges;
use ug_data::{Corpus, Style, prepare};
use ug_motion::ops::{RetargetOptions, apply_profile, retarget_classic, unify};
use ug_motion::{Motion, Profile, ProfileSet, ReadOptions, WriteOptions, read_bvh, write_bvh};

fn shared(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent (the shared test data is not part of the project)", p.display());
        None
    }
}

fn unified(path: &Path, profile: &Profile) -> Motion {
    let m = read_bvh(path, &ReadOptions::default()).unwrap().motion;
    unify(&apply_profile(&m, profile).unwrap(), profile).unwrap().0
}

#[test]
fn real_zeggs_and_its_trinity_retarget_prepare_end_to_end() {
    let (Some(bvh), Some(wav), Some(trinity_bvh)) = (
        shared("zeggs/067_Speech_2_x_1_0.bvh"),
        shared("zeggs/067_Speech_2_x_1_0.wav"),
        shared("trinity/gesticulatorUnity_gen_motion.bvh"),
    ) else {
        return;
    };
    let set = ProfileSet::builtin();
    let (zp, tp) = (set.resolve("zeggs").unwrap(), set.resolve("trinity").unwrap());
    let root = tempfile::tempdir().unwrap();
    let (zdir, tdir) = (root.path().join("zeggs"), root.path().join("trinity"));
    std::fs::create_dir_all(&zdir).unwrap();
    std::fs::create_dir_all(&tdir).unwrap();
    std::fs::copy(&bvh, zdir.join("067_Speech_2_x_1_0.bvh")).unwrap();
    std::fs::copy(&wav, zdir.join("067_Speech_2_x_1_0.wav")).unwrap();
    // The Trinity take: the ZEGGS motion retargeted by name onto the real Trinity skeleton.
    let source = unified(&bvh, &zp);
    let target = unified(&trinity_bvh, &tp);
    let scale = tp.height(target.skeleton()).unwrap() / zp.height(source.skeleton()).unwrap();
    let options = RetargetOptions { root_scale: scale, rotation_orders: Some(target.rotation_orders().to_vec()) };
    let on_trinity = retarget_classic(&source, target.skeleton(), &options).unwrap();
    write_bvh(tdir.join("067_Speech_2_x_1_0.bvh"), &on_trinity, &WriteOptions::default()).unwrap();
    std::fs::copy(&wav, tdir.join("067_Speech_2_x_1_0.wav")).unwrap();

    let out = root.path().join("corpus");
    let report = prepare(
        &PrepareOptions {
            sources: vec![(zp.clone(), zdir), (tp.clone(), tdir)],
            out: out.clone(),
            unknown_style: UnknownStyle::Neutral,
            unification: Default::default(),
            part_seconds: ug_data::prepare::PART_SECONDS,
        },
        &Silent,
    )
    .unwrap();
    assert!(report.index.skipped.is_empty(), "{:?}", report.index.skipped);
    let corpus = Corpus::open(&out).unwrap();
    assert_eq!(corpus.index.takes.len(), 2);
    for take in &corpus.index.takes {
        let s = corpus.skeleton(&take.skeleton).unwrap();
        let expected_channels = if take.skeleton == "zeggs" { 107 } else { 103 };
        assert_eq!(s.channels, expected_channels);
        // 2065 frames (68.83 s) → 2064, a whole number of latent frames; the WAV has 1,101,333
        // samples, cropped to 2064 · 16000 / 30.
        assert_eq!(take.frames, 2064, "{}", take.skeleton);
        assert_eq!(take.audio_samples, 1_100_800);
        assert_eq!(take.feature_frames, 3439);
        assert!((take.duration_s - 68.8).abs() < 1e-9);
        assert!(take.trimmed_s < 1.0 / 30.0, "{}: {}", take.skeleton, take.trimmed_s);
        let feature_span = (take.feature_frames - 1) as f64 * 0.02 + 0.025;
        assert!((feature_span - take.duration_s).abs() < 1.0 / 30.0);
        assert_eq!(take.style, Style::Neutral.index());
        let data = corpus.load_take(take).unwrap();
        assert!(data.motion.iter().all(|v| v.is_finite()) && data.fbank96.iter().all(|v| v.is_finite()));
        // Voiced frames exist in real speech, and the contact features are finite.
        assert!(data.fbank96.chunks_exact(96).filter(|f| f[95] == 1.0).count() > 300);
        assert!(data.contact.iter().all(|v| v.is_finite()));
    }
    assert_eq!(corpus.index.takes.iter().find(|t| t.skeleton == "zeggs").unwrap().style_label, "Speech");
    // The stored representation reproduces the processed ZEGGS motion's joint positions.
    let z = corpus.index.takes.iter().find(|t| t.skeleton == "zeggs").unwrap();
    let data = corpus.load_take(z).unwrap();
    let fk = source.fk();
    let skel = source.skeleton();
    for f in [0, 1000, 2063] {
        let p = positions_from_edges(&data.motion[f * 107..(f + 1) * 107], skel);
        for (j, pj) in p.iter().enumerate() {
            assert!((pj - fk.position(f, j)).norm() < 1e-3, "frame {f} joint {j}");
        }
    }
}
