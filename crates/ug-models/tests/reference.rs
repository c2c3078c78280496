//! The compat networks against the reference implementation's own classes: small random-weight
//! models saved in the released checkpoints' containers, with inputs and outputs recorded by the
//! reference (`tests/golden/ref_*`, see their READMEs).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use burn::tensor::{Tensor, TensorData};
use ug_models::checkpoint::{Entry, StateDict, read_pytorch, read_safetensors};
use ug_models::reference;

fn golden(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(file)
}

fn tensor<const D: usize>(e: &Entry, shape: [usize; D]) -> Tensor<D> {
    assert_eq!(e.values.len(), shape.iter().product::<usize>());
    Tensor::from_data(TensorData::new(e.values.clone(), shape), &ug_models::default_device())
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn max_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn io(dir: &str) -> StateDict {
    read_safetensors(&golden(&format!("{dir}/small.io.safetensors"))).unwrap()
}

/// x̂0 of the reference's `cross_local_attention3_style1` denoiser, conditional and with style
/// and seed masked, at steps 0 and 731, batch 2.
#[test]
fn denoiser_matches_the_reference() {
    let device = ug_models::default_device();
    let file = golden("ref_denoiser/small.pt");
    let dict = read_pytorch(&file, None).unwrap();
    let (model, config, unused) = reference::load_denoiser(&dict, reference::REFERENCE_HEADS, &file, &device).unwrap();
    assert!(unused.is_empty(), "unused keys: {unused:?}");
    assert_eq!((config.d_model, config.layers, config.ffn, config.x_dim, config.audio_dim), (128, 2, 256, 363, 1024));
    let io = io("ref_denoiser");
    let (b, x, t) = (2, config.x_dim, 36);
    let x_t = tensor(&io["x_t"], [b, x, t]);
    let seed = tensor(&io["seed"], [b, x, config.seed_frames]);
    let audio = tensor(&io["audio"], [b, t, config.audio_dim]);
    let style = tensor(&io["style"], [b, 7]);
    let steps = [0, 731];
    let mut worst = 0.0f32;
    for (keep, want) in [(1.0, "x0_pred"), (0.0, "x0_pred_uncond")] {
        let keep = Tensor::<1>::from_data(TensorData::new(vec![keep; b], [b]), &device);
        let cond = model.condition(audio.clone(), style.clone(), seed.clone(), keep.clone(), keep);
        let out = values(model.forward(x_t.clone(), &steps, &cond));
        let e = max_err(&out, &io[want].values);
        println!(
            "{want}: max |error| {e:.2e} (values up to {:.2})",
            io[want].values.iter().fold(0.0f32, |m, v| m.max(v.abs()))
        );
        worst = worst.max(e);
    }
    assert!(worst <= 1e-4, "{worst}");
}

/// A wrong head count loads (the shapes cannot tell) but computes something else: the parity
/// test above would catch it, and so does this.
#[test]
fn a_wrong_head_count_changes_the_output() {
    let device = ug_models::default_device();
    let file = golden("ref_denoiser/small.pt");
    let dict = read_pytorch(&file, None).unwrap();
    let (model, config, _) = reference::load_denoiser(&dict, 8, &file, &device).unwrap();
    let io = io("ref_denoiser");
    let (b, x) = (2, config.x_dim);
    let keep = Tensor::<1>::from_data(TensorData::new(vec![1.0; b], [b]), &device);
    let cond = model.condition(
        tensor(&io["audio"], [b, 36, config.audio_dim]),
        tensor(&io["style"], [b, 7]),
        tensor(&io["seed"], [b, x, config.seed_frames]),
        keep.clone(),
        keep,
    );
    let out = values(model.forward(tensor(&io["x_t"], [b, x, 36]), &[0, 731], &cond));
    assert!(max_err(&out, &io["x0_pred"].values) > 1e-3);
}

/// A checkpoint that lacks a tensor, or holds one of the wrong shape, names it and the shape it
/// should have.
#[test]
fn a_broken_denoiser_checkpoint_names_the_key() {
    let device = ug_models::default_device();
    let file = golden("ref_denoiser/small.pt");
    let mut dict = read_pytorch(&file, None).unwrap();
    dict.remove("seqTransEncoder.layers.1.norm2.bias");
    let e = reference::load_denoiser(&dict, 4, &file, &device).err().unwrap().to_string();
    assert!(
        e.contains("small.pt") && e.contains("missing 'seqTransEncoder.layers.1.norm2.bias' (expected shape [128])"),
        "{e}"
    );
    // Two problems: two lines, each naming the file.
    let mut dict = read_pytorch(&file, None).unwrap();
    dict.remove("embed_style.bias");
    dict.remove("output_process.poseFinal.weight");
    let e = reference::load_denoiser(&dict, 4, &file, &device).err().unwrap().to_string();
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 2, "{e}");
    assert!(lines.iter().all(|l| l.starts_with(&file.display().to_string())), "{e}");
    let mut dict = read_pytorch(&file, None).unwrap();
    dict.get_mut("output_process.poseFinal.bias").unwrap().shape = vec![181, 2];
    let e = reference::load_denoiser(&dict, 4, &file, &device).err().unwrap().to_string();
    assert!(e.contains("'output_process.poseFinal.bias' has shape [181, 2], expected [363]"), "{e}");
    // A truncated file.
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.path().join("cut.pt");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_pytorch(&cut, None).err().unwrap().to_string();
    assert!(e.contains("cut.pt") && !e.contains('\n'), "{e}");
}

/// The three sub-VQ-VAEs of `VQVAE_ulr` from the released container (`model_dict` beside a
/// pickled `EasyDict` of arguments): encoder output, distances, codes and the decoding of the
/// codes.
#[test]
fn vqvae_matches_the_reference() {
    use reference::VqPart;
    let device = ug_models::default_device();
    let file = golden("ref_vqvae/small.bin");
    let dict = read_pytorch(&file, Some("model_dict")).unwrap();
    let io = io("ref_vqvae");
    for (part, name, c) in [(VqPart::Upper, "upper", 64), (VqPart::Lower, "lower", 32), (VqPart::Root, "root", 16)] {
        let (model, book, config) = reference::load_vq(&dict, part, &file, &device).unwrap();
        assert_eq!((config.channels, config.width, config.code_width(), config.codes), (c, 64, 48, 512));
        let x = tensor(&io[&format!("{name}.x")], [2, 30, c]).swap_dims(1, 2);
        let u = model.encode(x);
        let e_enc = max_err(&values(u.clone()), &io[&format!("{name}.encoder_out")].values);
        let flat = u.swap_dims(1, 2).reshape([30, 48]);
        let e_dist = max_err(&values(book.distances(flat.clone())), &io[&format!("{name}.distance")].values);
        let codes = book.nearest(flat);
        let want: Vec<usize> = io[&format!("{name}.codes")].values.iter().map(|v| *v as usize).collect();
        assert_eq!(codes, want, "{name}: codes");
        let q = book.lookup(&codes, &device).reshape([2, 15, 48]).swap_dims(1, 2);
        let e_q = max_err(&values(q.clone()), &io[&format!("{name}.quantised")].values);
        let decoded = model.decode(q).swap_dims(1, 2);
        let e_dec = max_err(&values(decoded), &io[&format!("{name}.decoded")].values);
        println!("{name}: encoder {e_enc:.1e}, distances {e_dist:.1e}, quantised {e_q:.1e}, decoded {e_dec:.1e}");
        assert!(e_enc <= 1e-4 && e_q == 0.0 && e_dec <= 1e-4, "{name}");
        assert!(e_dist <= 1e-3, "{name}: distances {e_dist}");
    }
}

/// The reference's own folder of retargeting goldens: it holds windows of licensed motion, so it
/// is read from beside the project and the test skips when it is absent.
fn ref_retarget() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/golden/ref_retarget");
    if dir.join("small.io.safetensors").is_file() {
        Some(dir)
    } else {
        eprintln!("skipping: {} is absent", dir.display());
        None
    }
}

fn ref_spec(dir: &Path, key: &str, profile: &str, io: &StateDict) -> ug_models::retarget::SkeletonSpec {
    let graph: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("graph.json")).unwrap()).unwrap();
    let g = &graph[key];
    let profile = ug_motion::ProfileSet::builtin().resolve(profile).unwrap();
    let names: Vec<String> = serde_json::from_value(g["names"].clone()).unwrap();
    assert_eq!(names, profile.joints, "{key}: the profile's joints are the reference's");
    let parents: Vec<i64> = serde_json::from_value(g["topology"].clone()).unwrap();
    let offsets: Vec<[f64; 3]> = io[&format!("{}.offsets", key.to_lowercase())]
        .values
        .chunks(3)
        .map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])])
        .collect();
    ug_models::retarget::SkeletonSpec { name: profile.name.clone(), profile, parents, offsets, height: 170.0 }
}

/// Both topologies' static encoder, encoder and decoder, and retargeting through the latent in
/// both directions, against the reference's `AE` and `StaticEncoder` (kernel 5, full channels).
#[test]
fn retargeting_networks_match_the_reference() {
    let Some(dir) = ref_retarget() else { return };
    let device = ug_models::default_device();
    let io = read_safetensors(&dir.join("small.io.safetensors")).unwrap();
    let mut nets = Vec::new();
    for (topology, key, profile, c) in [(0, "Trinity", "trinity", 103), (1, "ZEGGS", "zeggs", 107)] {
        let folder = dir.join(format!("models/topology{topology}/16000"));
        let (ae_file, st_file) = (folder.join("auto_encoder.pt"), folder.join("static_encoder.pt"));
        let ae = read_pytorch(&ae_file, None).unwrap();
        let st = read_pytorch(&st_file, None).unwrap();
        let spec = ref_spec(&dir, key, profile, &io);
        let (net, config) = reference::load_retarget(&ae, &st, &spec, (&ae_file, &st_file), &device).unwrap();
        assert_eq!((config.motion_channels, config.kernel), ([4, 8, 16], 5));
        let p = profile;
        let statics = net.statics.forward(reference::static_input(&spec.offsets, &device));
        let e1 = max_err(&values(statics.level1.clone()), &io[&format!("{p}.static.1")].values);
        let e2 = max_err(&values(statics.level2.clone()), &io[&format!("{p}.static.2")].values);
        let input = tensor(&io[&format!("{p}.input")], [2, c, 64]);
        let latent = net.encoder.forward(input, &statics);
        let e_lat = max_err(&values(latent.clone()), &io[&format!("{p}.latent")].values);
        let decoded = net.decoder.forward(latent.clone(), &statics);
        let e_dec = max_err(&values(decoded), &io[&format!("{p}.decoded")].values);
        println!("{key}: static {e1:.1e} / {e2:.1e}, latent {e_lat:.1e}, decoded {e_dec:.1e}");
        assert!(e1.max(e2).max(e_lat).max(e_dec) <= 1e-4, "{key}");
        nets.push((net, statics, latent, c));
    }
    for (from, to, name) in [(0, 1, "trinity_to_zeggs"), (1, 0, "zeggs_to_trinity")] {
        let (net, statics, _, c) = &nets[to];
        let out = net.decoder.forward(nets[from].2.clone(), statics);
        assert_eq!(out.dims(), [2, *c, 64]);
        let e = max_err(&values(out), &io[&format!("{name}.decoded")].values);
        println!("{name}: {e:.1e}");
        assert!(e <= 1e-4, "{name}");
    }
}

/// A topology folder given for the other skeleton is one clear line.
#[test]
fn a_topology_mismatch_is_named() {
    let Some(dir) = ref_retarget() else { return };
    let device = ug_models::default_device();
    let io = read_safetensors(&dir.join("small.io.safetensors")).unwrap();
    let folder = dir.join("models/topology0/16000");
    let (ae_file, st_file) = (folder.join("auto_encoder.pt"), folder.join("static_encoder.pt"));
    let ae = read_pytorch(&ae_file, None).unwrap();
    let st = read_pytorch(&st_file, None).unwrap();
    let spec = ref_spec(&dir, "ZEGGS", "zeggs", &io);
    let e = reference::load_retarget(&ae, &st, &spec, (&ae_file, &st_file), &device).err().unwrap().to_string();
    assert!(e.contains("topology mismatch") && e.contains("auto_encoder.pt") && !e.contains('\n'), "{e}");
}
