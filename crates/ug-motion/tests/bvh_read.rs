//! The reader against what real BVH files contain, its located errors, and fuzzing.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use proptest::prelude::*;
use ug_motion::bvh::{BvhError, BvhReader, Channel, ParseErrorKind, parse_bvh};
use ug_motion::{ReadOptions, RotationOrder, Units, Vec3};

/// A file exercising the quirks of real exporters: metres, a namespace prefix, names with spaces
/// and dots, 6 channels on a non-root joint, a different Euler order per joint, a joint with a
/// single rotation channel, `End site` in lower case, scientific notation, `-0.0`, tabs, trailing
/// spaces, blank lines and `Frames:` followed by a tab.
const QUIRKS: &str = "HIERARCHY
ROOT mixamorig:Hips
{
\tOFFSET 0.0 0.9 0.0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation   
\tJOINT Left Up.Leg
\t{
\t\tOFFSET 0.1 -0.0 0
\t\tCHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Xrotation
\t\tEnd site
\t\t{
\t\t\tOFFSET 0 -4.5e-1 0
\t\t}
\t}

\tJOINT Spine{
\t\tOFFSET 0 1.0E-1 0
\t\tCHANNELS 1 Zrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 0.5 0
\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 0.2 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames:\t2
Frame Time: 3.3333333e-02

1.0 0.9 -2.0 90 0 0 0.1 0.0 0.0 0 0 0 -90 10 0 0
0 0.9 0 -0.0 0 0 0.12 0 0 0 0 0 0 0 0 0   
";

fn parse(text: &str) -> Result<ug_motion::BvhFile, BvhError> {
    parse_bvh(text, Path::new("test.bvh"), &ReadOptions::default())
}

#[test]
fn accepts_real_world_quirks() {
    let file = parse(QUIRKS).unwrap();
    let m = &file.motion;
    let names: Vec<&str> = m.skeleton().joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["mixamorig:Hips", "Left Up.Leg", "Spine", "Head"]);
    assert_eq!(m.skeleton().find("Hips"), Some(0), "namespace prefix is ignored when matching");
    assert_eq!(file.units, Units::Meters);
    assert!(file.units_detected);
    assert_eq!(file.channel_count(), 16);
    assert_eq!(file.channels[2], vec![Channel::Zrotation]);
    assert_eq!(m.frames(), 2);
    assert!((m.fps() - 30.0).abs() < 1e-5);
    assert_eq!(m.rotation_orders(), [RotationOrder::Zxy, RotationOrder::Yzx, RotationOrder::Zxy, RotationOrder::Xzy]);
    // Converted to centimetres; End Sites kept.
    assert!((m.skeleton().joint(3).offset - Vec3::new(0.0, 50.0, 0.0)).norm() < 1e-12);
    assert!((m.skeleton().joint(1).end_sites[0] - Vec3::new(0.0, -45.0, 0.0)).norm() < 1e-12);
    // Frame 0: root at (100, 90, -200) turned 90° about z; the spine turns −90° about z, so the
    // head offset (0, 50, 0) points up again in world space; the leg's position channels replace
    // its offset.
    let fk = m.fk();
    let spine = Vec3::new(100.0, 90.0, -200.0) + Vec3::new(-10.0, 0.0, 0.0);
    assert!((fk.position(0, 2) - spine).norm() < 1e-9, "{:?}", fk.position(0, 2));
    assert!((fk.position(0, 3) - (spine + Vec3::new(0.0, 50.0, 0.0))).norm() < 1e-9);
    assert!((fk.position(1, 1) - Vec3::new(12.0, 90.0, 0.0)).norm() < 1e-9);
}

#[test]
fn crlf_and_cr_free_variants_parse_identically() {
    let lf = parse(QUIRKS).unwrap();
    let crlf = parse(&QUIRKS.replace('\n', "\r\n")).unwrap();
    assert_eq!(lf.motion, crlf.motion);
    let bom = parse(&format!("\u{feff}{QUIRKS}")).unwrap();
    assert_eq!(lf.motion, bom.motion);
}

#[test]
fn units_can_be_given() {
    let opts = ReadOptions { units: Some(Units::Centimeters), ..ReadOptions::default() };
    let file = parse_bvh(QUIRKS, Path::new("q.bvh"), &opts).unwrap();
    assert!(!file.units_detected);
    assert!((file.motion.skeleton().joint(3).offset.y - 0.5).abs() < 1e-12);
}

/// Parses `text` expecting an error; returns (line, message).
fn error_of(text: &str) -> (usize, String) {
    match parse(text) {
        Ok(_) => panic!("parsed without error"),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("test.bvh:"), "message must name the file: {msg}");
            assert!(!msg.contains('\n'), "message must be one line: {msg}");
            (e.line().unwrap_or(0), msg)
        }
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn truncated_file_is_located() {
    let cut = &QUIRKS[..QUIRKS.find("JOINT Head").unwrap()];
    let (line, msg) = error_of(cut);
    assert!(msg.contains("end of file") && msg.contains("'Spine'"), "{msg}");
    assert_eq!(line, line_of(cut, "CHANNELS 1 Zrotation"), "points at the last line with text");
}

#[test]
fn missing_motion_section_is_located() {
    let cut = &QUIRKS[..QUIRKS.find("MOTION").unwrap()];
    let (_, msg) = error_of(cut);
    assert!(msg.contains("expected 'MOTION', found end of file"), "{msg}");
}

#[test]
fn short_frame_line_is_located() {
    let text = QUIRKS.replace("0 0.9 0 -0.0 0 0 0.12 0 0 0 0 0 0 0 0 0", "0 0.9 0 -0.0 0 0 0.12");
    let (line, msg) = error_of(&text);
    assert_eq!(line, line_of(&text, "0 0.9 0 -0.0 0 0 0.12"));
    assert!(msg.contains("frame 1 has 7 values, expected 16"), "{msg}");
}

#[test]
fn nan_value_is_located() {
    let text = QUIRKS.replace("-90 10 0 0", "-90 nan 0 0");
    let (line, msg) = error_of(&text);
    assert_eq!(line, line_of(&text, "-90 nan"));
    assert!(msg.contains("'nan' is not a finite number"), "{msg}");
}

#[test]
fn misspelt_keyword_names_what_was_expected() {
    let text = QUIRKS.replace("OFFSET 0 0.5 0", "OFSET 0 0.5 0");
    let (line, msg) = error_of(&text);
    assert_eq!(line, line_of(&text, "OFSET"));
    assert!(msg.contains("expected 'OFFSET', 'CHANNELS', 'JOINT', 'End Site' or '}', found 'OFSET'"), "{msg}");
}

#[test]
fn structural_errors() {
    let cases: [(&str, &str, &str); 9] = [
        ("JOINT Head", "JOINT Spine", "used twice"),
        ("CHANNELS 1 Zrotation", "CHANNELS 2 Zrotation Zrotation", "listed twice"),
        ("CHANNELS 1 Zrotation", "CHANNELS 1 Wrotation", "channel name"),
        ("CHANNELS 1 Zrotation", "CHANNELS 9 Zrotation", "channel count"),
        ("Frame Time: 3.3333333e-02", "Frame Time: 0", "not a positive"),
        ("Frames:\t2", "Frames: -2", "frame count"),
        ("Frames:\t2", "Frames: 5", "2 of the 5 frames"),
        ("\t\t\tOFFSET 0 0.5 0\n", "", "has no OFFSET"),
        ("OFFSET 0 1.0E-1 0", "OFFSET 0 inf 0", "not a finite number"),
    ];
    for (from, to, expect) in cases {
        let text = QUIRKS.replacen(from, to, 1);
        assert_ne!(text, QUIRKS, "{from}");
        let (_, msg) = error_of(&text);
        assert!(msg.contains(expect), "{from} → {to}: {msg}");
    }
    let two_roots = QUIRKS.replace("MOTION", "ROOT Other\n{\n}\nMOTION");
    assert!(error_of(&two_roots).1.contains("second ROOT 'Other'"));
    let (_, msg) = error_of("");
    assert!(msg.contains("expected 'HIERARCHY', found end of file"), "{msg}");
    let (_, msg) = error_of("HIERARCHY\nROOT\n{\n");
    assert!(msg.contains("joint name"), "{msg}");
}

#[test]
fn extra_lines_after_declared_frames_are_ignored() {
    let text = QUIRKS.replace("Frames:\t2", "Frames: 1");
    assert_eq!(parse(&text).unwrap().motion.frames(), 1);
}

#[test]
fn glued_labels_and_braces() {
    let text = QUIRKS.replace("Frames:\t2", "Frames:2").replace("ROOT mixamorig:Hips\n{", "ROOT mixamorig:Hips {");
    assert_eq!(parse(&text).unwrap().motion.frames(), 2);
}

#[test]
fn kind_is_typed() {
    let text = QUIRKS.replace("-90 10 0 0", "-90 1,5 0 0");
    match parse(&text) {
        Err(BvhError::Parse { kind: ParseErrorKind::Number(t), .. }) => assert_eq!(t, "1,5"),
        other => panic!("{other:?}"),
    }
}

/// Frames are read in parallel chunks; with bad lines in several chunks the one reported is
/// the first in the file, and a bad line comes before a short frame count.
#[test]
fn the_first_bad_frame_line_is_reported() {
    let mut text = String::from(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 600\nFrame Time: 0.1\n",
    );
    let header = text.lines().count();
    for f in 0..500 {
        text.push_str(match f {
            130 => "1 2 x3\n",
            420 => "1 2\n",
            _ => "1 2 3\n",
        });
    }
    match parse(&text) {
        Err(BvhError::Parse { kind: ParseErrorKind::Number(t), line, .. }) => {
            assert_eq!((t.as_str(), line), ("x3", header + 131));
        }
        other => panic!("{other:?}"),
    }
    let text = text.replace("1 2 x3", "1 2 3");
    match parse(&text) {
        Err(BvhError::Parse { kind: ParseErrorKind::FrameLength { frame, found, expected }, line, .. }) => {
            assert_eq!((frame, found, expected, line), (420, 2, 3, header + 421));
        }
        other => panic!("{other:?}"),
    }
    match parse(&text.replace("\n1 2\n", "\n1 2 3\n")) {
        Err(BvhError::Parse { kind: ParseErrorKind::Truncated { declared, found }, .. }) => {
            assert_eq!((declared, found), (600, 500));
        }
        other => panic!("{other:?}"),
    }
}

/// What [`BvhReader`] makes of `text` in blocks of `block` frames: the blocks joined, or the
/// first error's message and line.
fn read_in_blocks(text: &str, block: usize) -> Result<ug_motion::Motion, (String, Option<usize>)> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("test.bvh");
    std::fs::write(&path, text).unwrap();
    let fail = |e: BvhError| (e.to_string().replace(&path.display().to_string(), "test.bvh"), e.line());
    let mut reader = BvhReader::open(&path, &ReadOptions::default()).map_err(fail)?;
    let mut joined = reader.empty_motion().map_err(fail)?;
    while let Some(m) = reader.next_block(block).map_err(fail)? {
        assert!(m.frames() <= block.max(1) && m.frames() > 0);
        joined.append(&m).unwrap();
    }
    assert_eq!(reader.frames_read(), reader.declared_frames());
    Ok(joined)
}

fn check_blocks_agree(text: &str) -> Result<(), TestCaseError> {
    let whole = parse(text).map(|f| f.motion).map_err(|e| (e.to_string(), e.line()));
    for block in [1, 2, 7, 64, 100_000] {
        let blocks = read_in_blocks(text, block);
        prop_assert!(
            blocks == whole,
            "block {}: {:?} against {:?}",
            block,
            blocks.as_ref().err(),
            whole.as_ref().err()
        );
    }
    Ok(())
}

/// The block reader gives the whole-file reader's motion, and its errors with their lines, on
/// every file of this suite, on files that break lines oddly or end early, and on mutated files.
#[test]
fn the_block_reader_reads_what_the_whole_file_reader_reads() {
    let mut long = String::from(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 600\nFrame Time: 0.1\n",
    );
    for f in 0..600 {
        long.push_str(&format!("{f} 2 3\n"));
        if f % 97 == 0 {
            long.push_str("  \n");
        }
    }
    let z_up = QUIRKS.replace("OFFSET 0 0.5 0", "OFFSET 0 0 50").replace("OFFSET 0 1.0E-1 0", "OFFSET 0 0 10");
    let mut texts = vec![
        QUIRKS.to_string(),
        QUIRKS.replace('\n', "\r\n"),
        QUIRKS.trim_end().to_string(),
        QUIRKS.replace("Frame Time: 3.3333333e-02", "Frame\nTime:\n3.3333333e-02"),
        QUIRKS.replace("Frame Time: 3.3333333e-02", "FRAME TIME:3.3333333e-02"),
        QUIRKS.replace("Frames:\t2", "Frames: 3"),
        QUIRKS.replace("Frames:\t2", "Frames: 1"),
        QUIRKS.replace("Frames:\t2", "Frames: 0"),
        QUIRKS.replace("Frame Time: 3.3333333e-02", "Frame Time: 0.03 x"),
        QUIRKS.replace("Frame Time: 3.3333333e-02", "Frame Tim: 0.03"),
        QUIRKS.replace("0.12 0 0", "0.12 nan 0"),
        QUIRKS[..QUIRKS.find("MOTION").unwrap()].to_string(),
        z_up,
        long.clone(),
        long.replace("\n417 2 3\n", "\n417 2\n"),
        long.replace("\n130 2 3\n", "\n130 2 x3\n").replace("\n417 2 3\n", "\n417 2\n"),
        long[..long.len() - 40].to_string(),
        long[..long.len() - 1].to_string(),
        long.clone() + "1 2 3\n\n4 5 6",
    ];
    texts.push(long.replace("Frames: 600", "Frames: 601"));
    for text in &texts {
        check_blocks_agree(text).unwrap();
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = parse(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn never_panics_on_mutated_files(cut in 0usize..QUIRKS.len(), at in 0usize..QUIRKS.len(), byte in any::<u8>()) {
        let mut bytes = QUIRKS.as_bytes().to_vec();
        bytes[at] = byte;
        for text in [String::from_utf8_lossy(&bytes).into_owned(), QUIRKS[..cut].to_string()] {
            if let Err(e) = parse(&text) {
                let line = e.line().unwrap_or(1);
                prop_assert!(line >= 1 && line <= text.lines().count() + 1, "line {} of {}", line, e);
            }
        }
    }

    #[test]
    fn the_block_reader_agrees_on_mutated_files(cut in 0usize..QUIRKS.len(), at in 0usize..QUIRKS.len(), byte in any::<u8>()) {
        let mut bytes = QUIRKS.as_bytes().to_vec();
        bytes[at] = byte;
        check_blocks_agree(&String::from_utf8_lossy(&bytes))?;
        check_blocks_agree(&QUIRKS[..cut])?;
    }

    #[test]
    fn never_panics_on_shuffled_tokens(seed in any::<u64>()) {
        let mut tokens: Vec<&str> = QUIRKS.split_whitespace().collect();
        let mut s = seed;
        for i in (1..tokens.len()).rev() {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            tokens.swap(i, (s >> 33) as usize % (i + 1));
        }
        let _ = parse(&tokens.join(" "));
    }
}
