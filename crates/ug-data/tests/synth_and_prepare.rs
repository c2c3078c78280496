//! The synthetic corpus and `prepare`: determinism, the known gesture rules, shapes and frame
//! counts against SPEC.md, caching, and skipped files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use ug_data::prepare::{PrepareOptions, Silent, UnknownStyle};
use ug_data::representation::{channels, positions_from_edges};
use ug_data::synth::{SpeechSource, SynthOptions, gesture, plan, synth_corpus};
use ug_data::{Corpus, Split, Style, prepare};
use ug_motion::{ProfileSet, ReadOptions, read_bvh};

fn profiles() -> Vec<ug_motion::Profile> {
    let set = ProfileSet::builtin();
    vec![set.resolve("zeggs").unwrap(), set.resolve("trinity").unwrap()]
}

fn synth_into(dir: &Path, seed: u64) -> SynthOptions {
    let options = SynthOptions {
        profiles: profiles(),
        minutes: 0.5,
        out: dir.to_path_buf(),
        seed,
        speech: SpeechSource::Procedural,
        take_seconds: (4.0, 8.0),
        paired: false,
        all_styles: false,
    };
    synth_corpus(&options, &Silent).unwrap();
    options
}

/// Every file below `dir` with the SHA-256 of its content.
fn files(dir: &Path) -> Vec<(String, String)> {
    use sha2::{Digest, Sha256};
    let mut out: Vec<(String, String)> = walkdir::WalkDir::new(dir)
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_file())
        .map(|e| {
            let hash = Sha256::digest(std::fs::read(e.path()).unwrap()).iter().map(|b| format!("{b:02x}")).collect();
            (e.path().strip_prefix(dir).unwrap().display().to_string(), hash)
        })
        .collect();
    out.sort();
    out
}

#[test]
fn synth_is_deterministic_and_its_gesture_is_the_rule() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let options = synth_into(a.path(), 11);
    synth_into(b.path(), 11);
    assert_eq!(files(a.path()), files(b.path()), "same seed, same bytes");
    let takes = plan(&options);
    assert!(takes.iter().filter(|t| t.profile == "zeggs").map(|t| t.seconds).sum::<f64>() > 29.0);
    for take in &takes {
        let profile = options.profiles.iter().find(|p| p.name == take.profile).unwrap();
        // Style labels round-trip through the profile's file-name rule.
        let label = profile.style.label(&take.name).unwrap();
        assert_eq!(Style::from_label(&label), Some(take.style), "{}", take.name);
        // The written BVH is the rule applied to the written WAV.
        let dir = a.path().join(&take.profile);
        let audio = ug_audio::read_wav(dir.join(format!("{}.wav", take.name))).unwrap().samples;
        let written = read_bvh(dir.join(format!("{}.bvh", take.name)), &ReadOptions::default()).unwrap().motion;
        let rest = profile.rest_skeleton().unwrap();
        let order = profile.rest.as_ref().unwrap().rotation_order;
        let truth = gesture::gesture_for_audio(&audio, take.style, &rest, profile, order, take.seed).unwrap();
        assert_eq!(written.frames(), truth.frames());
        let (fw, ft) = (written.fk(), truth.fk());
        for f in (0..truth.frames()).step_by(7) {
            for j in 0..truth.joints() {
                assert!((fw.position(f, j) - ft.position(f, j)).norm() < 1e-3, "{} frame {f} joint {j}", take.name);
            }
        }
    }
    assert_ne!(files(a.path()), files(synth_into(tempfile::tempdir().unwrap().path(), 12).out.as_path()));
}

#[test]
fn all_styles_gives_a_fixed_label_profile_every_style() {
    // mixamo22's [style] rule is the fixed label Neutral: its takes hold Neutral motion only,
    // unless all seven styles are asked for, which its take names then carry.
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/profiles");
    let mixamo = ug_motion::Profile::from_file(&assets.join("mixamo22.toml")).unwrap();
    let mut options = SynthOptions {
        profiles: vec![mixamo.clone()],
        minutes: 2.0,
        out: "unused".into(),
        seed: 3,
        speech: SpeechSource::Procedural,
        take_seconds: (8.0, 12.0),
        paired: false,
        all_styles: false,
    };
    let styles = |takes: &[ug_data::synth::SynthTake]| -> std::collections::BTreeSet<String> {
        takes.iter().map(|t| t.style.name().to_string()).collect()
    };
    let fixed = plan(&options);
    assert_eq!(styles(&fixed), ["Neutral".to_string()].into());
    assert!(fixed.iter().all(|t| t.name.starts_with("mixamo22_synth_") && t.name.len() == "mixamo22_synth_000".len()));
    options.all_styles = true;
    let all = plan(&options);
    assert_eq!(styles(&all).len(), Style::ALL.len(), "{:?}", styles(&all));
    for t in &all {
        let neutral = t.style == Style::Neutral;
        assert_eq!(t.name.ends_with(&format!("_{}", t.style.name())), !neutral, "{} ({})", t.name, t.style.name());
    }
    // The fixed rule still reads its own label back from every name.
    for t in &all {
        assert_eq!(mixamo.style.label(&t.name).as_deref(), Some("Neutral"), "{}", t.name);
    }
}

#[test]
fn paired_takes_are_one_performance_on_rigs_with_other_spines() {
    // Trinity and ZEGGS have six spine joints between root and head, mixamo22 four and toon16
    // two: the seed's draws of arm strokes, sway and knees must not depend on that.
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/profiles");
    let mut rigs = profiles();
    for name in ["mixamo22", "toon16"] {
        rigs.push(ug_motion::Profile::from_file(&assets.join(format!("{name}.toml"))).unwrap());
    }
    let voice = ug_data::synth::speech::Voice::new(200.0, Style::Happy);
    let audio = ug_data::synth::speech::procedural_speech(12.0, voice, 7);
    // Per rig and frame: the root's rotation and both arms' upper-arm and forearm rotations.
    let performances: Vec<Vec<[ug_motion::Quat; 5]>> = rigs
        .iter()
        .map(|p| {
            let rest = p.rest_skeleton().unwrap();
            let m =
                gesture::gesture_for_audio(&audio, Style::Happy, &rest, p, ug_motion::RotationOrder::Zyx, 9).unwrap();
            let [_, _, _, l, r] = p.end_effector_indices(&rest).unwrap();
            let fore = |h: usize| rest.parent(h).unwrap();
            let upper = |h: usize| rest.parent(fore(h)).unwrap();
            (0..m.frames()).map(|f| [0, upper(l), fore(l), upper(r), fore(r)].map(|j| m.rotation(f, j))).collect()
        })
        .collect();
    let strokes = performances[0].iter().filter(|q| q[1].angle_to(&performances[0][0][1]) > 0.1).count();
    assert!(strokes > 30, "the take should have strokes: {strokes} frames");
    for (p, perf) in rigs.iter().zip(&performances).skip(1) {
        assert_eq!(perf.len(), performances[0].len(), "{}", p.name);
        for (f, (a, b)) in perf.iter().zip(&performances[0]).enumerate() {
            for k in 0..5 {
                assert!(
                    a[k].angle_to(&b[k]) < 1e-9,
                    "{} frame {f}: rotation {k} differs from {}'s",
                    p.name,
                    rigs[0].name
                );
            }
        }
    }
}

/// Mean speed of both hands (cm per frame) of a motion.
fn hand_speed(m: &ug_motion::Motion, profile: &ug_motion::Profile) -> f64 {
    let [_, _, _, l, r] = profile.end_effector_indices(m.skeleton()).unwrap();
    let fk = m.fk();
    let mut total = 0.0;
    for f in 1..m.frames() {
        total +=
            (fk.position(f, l) - fk.position(f - 1, l)).norm() + (fk.position(f, r) - fk.position(f - 1, r)).norm();
    }
    total / (m.frames() - 1) as f64
}

#[test]
fn styles_shape_the_gesture_as_documented() {
    let p = &profiles()[0];
    let rest = p.rest_skeleton().unwrap();
    let voice = ug_data::synth::speech::Voice::new(200.0, Style::Neutral);
    let audio = ug_data::synth::speech::procedural_speech(12.0, voice, 5);
    let speed = |style| {
        let m = gesture::gesture_for_audio(&audio, style, &rest, p, ug_motion::RotationOrder::Zyx, 1).unwrap();
        hand_speed(&m, p)
    };
    let (angry, neutral, sad, still) =
        (speed(Style::Angry), speed(Style::Neutral), speed(Style::Sad), speed(Style::Still));
    assert!(
        angry > neutral && neutral > sad && sad > still,
        "angry {angry}, neutral {neutral}, sad {sad}, still {still}"
    );
    // Silence gives no strokes: the hands only follow the slow idle sway.
    let quiet =
        gesture::gesture_for_audio(&vec![0.0; 16_000 * 4], Style::Angry, &rest, p, ug_motion::RotationOrder::Zyx, 1)
            .unwrap();
    assert!(hand_speed(&quiet, p) < 0.2 * angry, "silence {}", hand_speed(&quiet, p));
}

fn prepare_dirs(synth: &Path, out: &Path, unknown: UnknownStyle) -> ug_data::PrepareReport {
    let sources = profiles().into_iter().map(|p| (p.clone(), synth.join(&p.name))).collect();
    prepare(
        &PrepareOptions {
            sources,
            out: out.to_path_buf(),
            unknown_style: unknown,
            unification: Default::default(),
            part_seconds: ug_data::prepare::PART_SECONDS,
        },
        &Silent,
    )
    .unwrap()
}

#[test]
fn prepare_gives_spec_shapes_and_aligned_audio() {
    let root = tempfile::tempdir().unwrap();
    let synth = root.path().join("synth");
    synth_into(&synth, 3);
    let out = root.path().join("corpus");
    let report = prepare_dirs(&synth, &out, UnknownStyle::Skip);
    assert!(report.index.skipped.is_empty(), "{:?}", report.index.skipped);
    let corpus = Corpus::open(&out).unwrap();
    let by_name = |n: &str| corpus.skeleton(n).unwrap();
    assert_eq!((by_name("trinity").channels, by_name("zeggs").channels), (103, 107));
    assert_eq!((by_name("trinity").edges, by_name("zeggs").edges), (25, 26));
    for take in &corpus.index.takes {
        let data = corpus.load_take(take).unwrap();
        let s = by_name(&take.skeleton);
        assert_eq!(data.channels, s.channels);
        assert_eq!(data.frames(), take.frames);
        assert_eq!(take.frames % 4, 0);
        assert_eq!(data.contact.len(), take.frames * 27);
        assert_eq!(data.audio.len(), take.frames * 16_000 / 30);
        assert_eq!(take.feature_frames, ug_audio::fbank::frame_count(data.audio.len()));
        assert_eq!(data.fbank96.len(), take.feature_frames * 96);
        // Audio, features and motion cover the same time to within one motion frame.
        let wav = ug_audio::read_wav(&take.wav).unwrap();
        assert!((wav.duration() - take.duration_s).abs() < 4.0 / 30.0 + 1e-9, "{}", take.name);
        assert!((data.audio.len() as f64 / 16_000.0 - take.duration_s).abs() < 1.0 / 30.0);
        assert!(
            ((take.feature_frames as f64 - 1.0) * 0.02 + 0.025 - take.duration_s).abs() < 1.0 / 30.0,
            "{}",
            take.name
        );
        // The stored audio is the WAV's first samples.
        assert!(data.audio.iter().zip(&wav.samples).all(|(a, b)| (a - b).abs() < 1e-6));
        // The representation reproduces the BVH's joint positions (SPEC §2.6 FK).
        let profile = &s.profile;
        let bvh = read_bvh(&take.bvh, &ReadOptions::default()).unwrap().motion;
        let kept = ug_motion::ops::apply_profile(&bvh, profile).unwrap();
        let (unified, _) = ug_motion::ops::unify(&kept, profile).unwrap();
        let fk = unified.fk();
        let offsets: Vec<[f64; 3]> = data.offsets.chunks_exact(3).map(|o| [o[0], o[1], o[2]].map(f64::from)).collect();
        let rest = ug_motion::Skeleton::from_parts(&profile.joints, &s.parents, &offsets).unwrap();
        for f in [0, take.frames / 2, take.frames - 1] {
            let p = positions_from_edges(&data.motion[f * s.channels..(f + 1) * s.channels], &rest);
            for (j, pj) in p.iter().enumerate() {
                assert!((pj - fk.position(f, j)).norm() < 1e-3, "{} frame {f} joint {j}", take.name);
            }
        }
    }
    let stats = corpus.load_stats(by_name("zeggs")).unwrap();
    assert_eq!((stats.mean.len(), stats.std.len()), (107, 107));
    // Quaternion w components of a body that hardly turns have means near 1.
    assert!(stats.mean[0] > 0.9, "{}", stats.mean[0]);
    let zeggs_takes: Vec<_> = corpus.index.takes.iter().filter(|t| t.skeleton == "zeggs").collect();
    assert!(zeggs_takes.iter().any(|t| t.split == Split::Train));
    assert_eq!(channels(27), 107);
}

#[test]
fn prepare_is_incremental_and_reproducible() {
    let root = tempfile::tempdir().unwrap();
    let synth = root.path().join("synth");
    synth_into(&synth, 4);
    let out = root.path().join("corpus");
    let first = prepare_dirs(&synth, &out, UnknownStyle::Skip);
    let before = files(&out);
    let again = prepare_dirs(&synth, &out, UnknownStyle::Skip);
    assert_eq!((again.computed, again.cached), (0, first.computed));
    assert_eq!(files(&out), before, "a re-run writes the same bytes");
    // Changing one file recomputes only that take; its old shard is removed.
    let take = &first.index.takes[0];
    let mut text = std::fs::read_to_string(&take.bvh).unwrap();
    text = text.replacen("Frame Time: 0.03333333", "Frame Time: 0.03333334", 1);
    std::fs::write(&take.bvh, text).unwrap();
    let third = prepare_dirs(&synth, &out, UnknownStyle::Skip);
    assert_eq!((third.computed, third.cached), (1, first.computed - 1));
    assert!(!out.join(&take.shard).exists());
    assert_eq!(std::fs::read_dir(out.join("shards")).unwrap().count(), first.index.takes.len());
    // A fresh corpus folder from the same inputs is identical to the incremental one.
    let fresh = root.path().join("fresh");
    prepare_dirs(&synth, &fresh, UnknownStyle::Skip);
    assert_eq!(files(&fresh), files(&out));
}

#[test]
fn broken_and_unpaired_files_are_skipped_with_reasons() {
    let root = tempfile::tempdir().unwrap();
    let synth = root.path().join("synth");
    synth_into(&synth, 5);
    let z = synth.join("zeggs");
    std::fs::write(z.join("900_Happy_broken.bvh"), "HIERARCHY\nROOT Hips\n{\n").unwrap();
    std::fs::copy(z.join("000_Happy_synth.wav"), z.join("900_Happy_broken.wav")).unwrap();
    std::fs::copy(z.join("000_Happy_synth.wav"), z.join("901_Sad_lonely.wav")).unwrap();
    std::fs::write(z.join("902_Sad_noaudio.bvh"), std::fs::read(z.join("001_Sad_synth.bvh")).unwrap()).unwrap();
    std::fs::copy(z.join("001_Sad_synth.bvh"), z.join("903_Speech_talk.bvh")).unwrap();
    std::fs::copy(z.join("001_Sad_synth.wav"), z.join("903_Speech_talk.wav")).unwrap();
    std::fs::write(z.join("904_Old_badwav.wav"), b"not audio at all").unwrap();
    std::fs::copy(z.join("001_Sad_synth.bvh"), z.join("904_Old_badwav.bvh")).unwrap();
    let report = prepare_dirs(&synth, &root.path().join("corpus"), UnknownStyle::Skip);
    let reason = |stem: &str| {
        report.index.skipped.iter().find(|s| s.path.contains(stem)).map(|s| s.reason.clone()).unwrap_or_default()
    };
    assert!(reason("900_Happy_broken").contains("900_Happy_broken.bvh:3:"), "{}", reason("900_Happy_broken"));
    assert!(reason("901_Sad_lonely").contains("no BVH"));
    assert!(reason("902_Sad_noaudio").contains("no WAV"));
    assert!(reason("903_Speech_talk").contains("style 'Speech'"));
    assert!(reason("904_Old_badwav").contains("not a WAV file"), "{}", reason("904_Old_badwav"));
    let kept = prepare_dirs(&synth, &root.path().join("corpus2"), UnknownStyle::Neutral);
    let talk = kept.index.takes.iter().find(|t| t.name == "903_Speech_talk").unwrap();
    assert_eq!((talk.style_label.as_str(), talk.style), ("Speech", Style::Neutral.index()));
}

#[test]
fn espeak_speech_when_installed() {
    if !ug_data::synth::speech::espeak_available() {
        eprintln!("skipping: espeak-ng is not installed (Debian: apt-get install espeak-ng)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let options = SynthOptions {
        profiles: profiles(),
        minutes: 0.1,
        out: dir.path().to_path_buf(),
        seed: 2,
        speech: SpeechSource::Espeak,
        take_seconds: (5.0, 6.0),
        paired: false,
        all_styles: false,
    };
    let manifest = synth_corpus(&options, &Silent).unwrap();
    assert!(manifest.takes.iter().all(|t| t.speech == SpeechSource::Espeak));
    let take = &manifest.takes[0];
    let audio = ug_audio::read_wav(dir.path().join(&take.profile).join(format!("{}.wav", take.name))).unwrap();
    assert!((audio.duration() - take.seconds).abs() < 1e-3);
    let f = ug_audio::Fbank96::new().compute(&audio.samples);
    let voiced = (0..f.frames).filter(|&k| f.frame(k)[95] == 1.0).count();
    assert!(voiced > f.frames / 10, "espeak speech is voiced: {voiced} of {} frames", f.frames);
    // And it prepares like any other take.
    let report = prepare_dirs(dir.path(), &dir.path().join("corpus"), UnknownStyle::Skip);
    assert_eq!(report.index.takes.len(), manifest.takes.len());
}

/// Two seconds of the rules' Happy motion on the ZEGGS rest skeleton: profile, skeleton, motion.
fn zeggs_gesture() -> (ug_motion::Profile, ug_motion::Skeleton, ug_motion::Motion) {
    let profile = ProfileSet::builtin().resolve("zeggs").unwrap();
    let rest = profile.rest_skeleton().unwrap();
    let voice = ug_data::synth::speech::Voice::new(200.0, Style::Happy);
    let audio = ug_data::synth::speech::procedural_speech(2.0, voice, 3);
    let m =
        gesture::gesture_for_audio(&audio, Style::Happy, &rest, &profile, ug_motion::RotationOrder::Zyx, 3).unwrap();
    (profile, rest, m)
}

#[test]
fn virtual_joint_layout_reproduces_edge_fk_and_spec_order() {
    let (_, rest, m) = zeggs_gesture();
    let mut rows = ug_data::representation::edge_frames(&m);
    // Make the branch copies of Spine3 disagree, as decoder output can.
    let c = channels(rest.len());
    let spine3_children: Vec<usize> = (1..rest.len()).filter(|&k| rest.parent(k) == Some(14)).collect();
    for frame in rows.chunks_exact_mut(c) {
        let e = spine3_children[1] - 1;
        let q = ug_motion::rotation::quat_to_wxyz(&ug_motion::Axis::Z.rotation(10.0));
        frame[4 * e..4 * e + 4].copy_from_slice(&q.map(|x| x as f32));
    }
    let v = ug_data::representation::virtual_joint_motion(&rows, &rest, 1.0 / 30.0).unwrap();
    let names: Vec<&str> = v.skeleton().joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "Hips",
            "LeftUpLeg_virtual",
            "LeftUpLeg",
            "LeftLeg",
            "LeftFoot",
            "LeftToeBase",
            "LeftToeBaseEnd",
            "RightUpLeg_virtual",
            "RightUpLeg",
            "RightLeg",
            "RightFoot",
            "RightToeBase",
            "RightToeBaseEnd",
            "Spine_virtual",
            "Spine",
            "Spine1",
            "Spine2",
            "Spine3",
            "Neck_virtual",
            "Neck",
            "Neck1",
            "Head",
            "HeadEnd",
            "LeftShoulder_virtual",
            "LeftShoulder",
            "LeftArm",
            "LeftForeArm",
            "LeftHand",
            "RightShoulder_virtual",
            "RightShoulder",
            "RightArm",
            "RightForeArm",
            "RightHand",
        ]
    );
    let fk = v.fk();
    for f in [0, 30, 59] {
        let expected = positions_from_edges(&rows[f * c..(f + 1) * c], &rest);
        for (j, p) in expected.iter().enumerate() {
            let k = v.skeleton().find(rest.name(j)).unwrap();
            assert!((fk.position(f, k) - p).norm() < 1e-3, "frame {f} joint {}", rest.name(j));
        }
    }
    // Without disagreeing copies, the plain layout reproduces the motion too.
    let plain =
        ug_data::representation::motion_from_edges(&ug_data::representation::edge_frames(&m), &rest, 1.0 / 30.0)
            .unwrap();
    let (fa, fb) = (plain.fk(), m.fk());
    assert!((fa.position(20, 26) - fb.position(20, 26)).norm() < 1e-3);
}

/// Decoder output gives each branch copy of a joint its own rotation. The skeleton layout
/// averages the copies at the branching joint and lets every joint below turn as in the per-edge
/// FK: the bone vectors below the branch's children match it exactly, and each child moves by at
/// most its offset times the copies' disagreement. Taking the first copy for every child (the
/// spine's copy of the hips for the legs) moves the feet by centimetres.
#[test]
fn skeleton_layout_follows_edge_fk_when_branch_copies_disagree() {
    use ug_data::representation::{edge_frames, motion_from_edges};
    let (profile, rest, m) = zeggs_gesture();
    let mut rows = edge_frames(&m);
    let c = channels(rest.len());
    let n = rest.len();
    // Every copy of the root's rotation (one per child: the legs and the spine) turned its own way by 3°.
    let root_children: Vec<usize> = (1..n).filter(|&k| rest.parent(k) == Some(0)).collect();
    assert!(root_children.len() >= 3, "{root_children:?}");
    let axes = [ug_motion::Axis::X, ug_motion::Axis::Z, ug_motion::Axis::Y];
    for frame in rows.chunks_exact_mut(c) {
        for (i, &k) in root_children.iter().enumerate() {
            let e = k - 1;
            let wxyz = [frame[4 * e], frame[4 * e + 1], frame[4 * e + 2], frame[4 * e + 3]].map(f64::from);
            let q = ug_motion::rotation::quat_from_wxyz(wxyz).unwrap();
            let turned = ug_motion::rotation::quat_to_wxyz(&(q * axes[i % 3].rotation(3.0)));
            frame[4 * e..4 * e + 4].copy_from_slice(&turned.map(|x| x as f32));
        }
    }
    let motion = motion_from_edges(&rows, &rest, 1.0 / 30.0).unwrap();
    let fk = motion.fk();
    let max_child_offset = root_children.iter().map(|&k| rest.joint(k).offset.norm()).fold(0.0, f64::max);
    for f in [0, 30, 59] {
        let expected = positions_from_edges(&rows[f * c..(f + 1) * c], &rest);
        for j in 1..n {
            let p = rest.parent(j).unwrap();
            let moved = (fk.position(f, j) - expected[j]).norm();
            // 3° and an equal weight of the other copies: at most ~2·sin(1.5°)·offset + noise.
            assert!(moved < 0.06 * max_child_offset + 1e-3, "frame {f} {}: {moved} cm", rest.name(j));
            if p != 0 {
                let bone = fk.position(f, j) - fk.position(f, p);
                let truth = expected[j] - expected[p];
                assert!((bone - truth).norm() < 1e-3, "frame {f} {}: bone {bone:?} vs {truth:?}", rest.name(j));
            }
        }
    }
    // The first-copy rule this replaces moves the feet by more.
    let feet = profile.end_effector_indices(&rest).unwrap();
    let expected = positions_from_edges(&rows[..c], &rest);
    let first_copy = {
        let mut r = rows[..c].to_vec();
        for &k in &root_children[1..] {
            let (src, dst) = (4 * (root_children[0] - 1), 4 * (k - 1));
            let q: Vec<f32> = r[src..src + 4].to_vec();
            r[dst..dst + 4].copy_from_slice(&q);
        }
        positions_from_edges(&r, &rest)
    };
    let off =
        |p: &[ug_motion::Vec3]| (p[feet[0]] - expected[feet[0]]).norm().max((p[feet[1]] - expected[feet[1]]).norm());
    let ours = off(&(0..n).map(|j| fk.position(0, j)).collect::<Vec<_>>());
    assert!(off(&first_copy) > 3.0 * ours.max(0.1), "first copy {} cm, averaged {ours} cm", off(&first_copy));
}

/// A take longer than the part length is prepared as consecutive parts, each a take of the
/// corpus in the whole file's split, whose motion and audio are the whole take's from its start
/// on; the parts are cached like whole takes, and a take no longer than the part stays whole.
#[test]
fn long_takes_are_prepared_in_parts() {
    let root = tempfile::tempdir().unwrap();
    let synth = root.path().join("synth");
    let zeggs = ProfileSet::builtin().resolve("zeggs").unwrap();
    let options = SynthOptions {
        profiles: vec![zeggs.clone()],
        minutes: 0.75,
        out: synth.clone(),
        seed: 3,
        speech: SpeechSource::Procedural,
        take_seconds: (45.0, 45.0),
        paired: false,
        all_styles: false,
    };
    synth_corpus(&options, &Silent).unwrap();
    let run = |out: &Path, part_seconds: f64| {
        let sources = vec![(zeggs.clone(), synth.join("zeggs"))];
        let options = PrepareOptions {
            sources,
            out: out.to_path_buf(),
            unknown_style: UnknownStyle::Skip,
            unification: Default::default(),
            part_seconds,
        };
        prepare(&options, &Silent).unwrap()
    };
    let (whole_dir, parts_dir) = (root.path().join("whole"), root.path().join("parts"));
    let whole = run(&whole_dir, f64::INFINITY);
    assert_eq!(whole.index.takes.len(), 1);
    assert_eq!(
        files(&whole_dir),
        files(&{
            let same = root.path().join("same");
            run(&same, 60.0);
            same
        }),
        "a take shorter than the part is prepared whole"
    );
    let parts = run(&parts_dir, 20.0);
    let stem = &whole.index.takes[0].name;
    let names: Vec<&str> = parts.index.takes.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, [format!("{stem}.part01"), format!("{stem}.part02"), format!("{stem}.part03")]);
    let (wc, pc) = (Corpus::open(&whole_dir).unwrap(), Corpus::open(&parts_dir).unwrap());
    let w = wc.load_take(&wc.index.takes[0]).unwrap();
    let c = w.channels;
    let mut frames = 0;
    for (k, take) in pc.index.takes.iter().enumerate() {
        let part = take.part.as_ref().unwrap();
        assert_eq!((part.take.as_str(), part.index, part.of), (stem.as_str(), k + 1, 3));
        assert!((part.start_s - 20.0 * k as f64).abs() < 1e-4, "{}", part.start_s);
        assert_eq!(take.split, wc.index.takes[0].split);
        let p = pc.load_take(take).unwrap();
        let at = (part.start_s * 30.0).round() as usize;
        assert_eq!(p.motion.len(), take.frames * c);
        // Each part is re-centred on its first frame's root (x, z), as a take is.
        let whole_rows = w.motion[at * c..].chunks_exact(c);
        let (x0, z0) = (w.motion[at * c + c - 3], w.motion[at * c + c - 1]);
        let mut gap = 0.0f32;
        for (a, b) in p.motion.chunks_exact(c).zip(whole_rows) {
            let shifted = [b[c - 3] - x0, b[c - 2], b[c - 1] - z0];
            let rows = a[..c - 3].iter().zip(&b[..c - 3]).chain(a[c - 3..].iter().zip(&shifted));
            gap = rows.map(|(a, b)| (a - b).abs()).fold(gap, f32::max);
        }
        assert!(gap < 1e-3, "part {}: motion differs from the whole take's by {gap}", k + 1);
        let s0 = (part.start_s * 16_000.0).round() as usize;
        let gap = p.audio.iter().zip(&w.audio[s0..]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(gap < 1e-4, "part {}: audio differs from the whole take's by {gap}", k + 1);
        assert_eq!(p.audio.len(), take.frames * 16_000 / 30);
        frames += take.frames;
    }
    assert_eq!(&pc.index.takes[..2].iter().map(|t| t.frames).collect::<Vec<_>>(), &[600, 600]);
    assert!(frames.abs_diff(whole.index.takes[0].frames) < 8, "{frames} frames in parts");
    let before = files(&parts_dir);
    let again = run(&parts_dir, 20.0);
    assert_eq!((again.computed, again.cached), (0, 3));
    assert_eq!(files(&parts_dir), before, "a re-run writes the same bytes");
    // Another part length makes other parts and removes the old ones.
    let other = run(&parts_dir, 30.0);
    assert_eq!((other.computed, other.index.takes.len()), (2, 2));
    assert_eq!(std::fs::read_dir(parts_dir.join("shards")).unwrap().count(), 2);
}
