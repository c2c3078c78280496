//! WavLM against the Hugging Face reference: two tiny random-weight models (`golden/wavlm/`,
//! made by `transformers` 5.27.1 in eval mode; see its README) in the Large layout (layer-norm
//! extractor, pre-LN) and the Base layout (group-norm extractor, post-LN), on 1.5 s of speech.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use burn::tensor::{Tensor, TensorData};
use ug_models::wavlm::weights::{Entry, StateDict, read_safetensors, rename_hf};
use ug_models::wavlm::{WavLm, WavLmConfig, WavLmError};

fn golden(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/wavlm").join(file)
}

fn load(variant: &str) -> (WavLmConfig, StateDict, StateDict) {
    let config =
        WavLmConfig::from_hf_json(&std::fs::read_to_string(golden(&format!("{variant}.config.json"))).unwrap())
            .unwrap();
    let model = read_safetensors(&golden(&format!("{variant}.model.safetensors"))).unwrap();
    let io = read_safetensors(&golden(&format!("{variant}.io.safetensors"))).unwrap();
    (config, model, io)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn max_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Every output of `model` on the golden input, against the reference; returns the worst error.
fn check(model: &WavLm, io: &StateDict) -> f32 {
    let device = ug_models::default_device();
    let input = &io["input_values"];
    let x = Tensor::<2>::from_data(TensorData::new(input.values.clone(), [1, input.values.len()]), &device);
    let out = model.forward(x, None);
    let mut worst = max_err(&values(out.extract_features.clone()), &io["extract_features"].values);
    let mut errors = vec![format!("extract_features {worst:.1e}")];
    for (n, state) in out.hidden_states.iter().enumerate() {
        let e = max_err(&values(state.clone()), &io[&format!("hidden_states.{n}")].values);
        errors.push(format!("hidden_states.{n} {e:.1e}"));
        worst = worst.max(e);
    }
    eprintln!("{}", errors.join(", "));
    assert_eq!(out.hidden_states.len(), model.config().layers + 1);
    let last = values(out.last_hidden_state.clone().unwrap());
    worst.max(max_err(&last, &io["last_hidden_state"].values))
}

#[test]
fn both_layouts_match_the_reference() {
    let device = ug_models::default_device();
    for variant in ["large_like", "base_like"] {
        let (config, dict, io) = load(variant);
        let model = WavLm::from_state_dict(config, dict, &device).unwrap();
        let worst = check(&model, &io);
        println!(
            "{variant}: max |error| over extract_features, every hidden state and last_hidden_state = {worst:.2e}"
        );
        assert!(worst <= 1e-4, "{variant}: {worst}");
        // The features API gives the last state, unchunked and chunked alike.
        let samples = &io["input_values"].values;
        let whole = model.features(samples, None);
        assert!(max_err(&whole, &io["last_hidden_state"].values) <= 1e-4);
    }
}

#[test]
fn every_naming_scheme_loads_and_gives_the_same_output() {
    let device = ug_models::default_device();
    let dir = tempfile::tempdir().unwrap();
    for variant in ["large_like", "base_like"] {
        let (config, dict, io) = load(variant);
        for scheme in ["weight_g", "microsoft"] {
            let renamed = rename_hf(&dict, scheme);
            assert!(renamed.keys().any(|k| !dict.contains_key(k)), "{scheme} renamed nothing");
            let model = WavLm::from_state_dict(config.clone(), renamed.clone(), &device).unwrap();
            let worst = check(&model, &io);
            assert!(worst <= 1e-4, "{variant}/{scheme}: {worst}");
            // The same through files: a hub-style folder (config.json + model.safetensors).
            let folder = dir.path().join(format!("{variant}-{scheme}"));
            std::fs::create_dir_all(&folder).unwrap();
            std::fs::copy(golden(&format!("{variant}.config.json")), folder.join("config.json")).unwrap();
            write_safetensors(&folder.join("model.safetensors"), &renamed);
            let opened = WavLm::open(&folder, &device).unwrap();
            assert!(check(&opened, &io) <= 1e-4);
        }
        let opened = WavLm::open(&golden(&format!("{variant}.model.safetensors")), &device);
        // Beside the golden weights the config is named differently: a clear error.
        assert!(matches!(opened, Err(WavLmError::Config(_))), "{:?}", opened.err());
    }
}

fn write_safetensors(path: &Path, dict: &StateDict) {
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = dict
        .iter()
        .map(|(k, e)| (k.clone(), e.values.iter().flat_map(|v| v.to_le_bytes()).collect(), e.shape.clone()))
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView)> = bytes
        .iter()
        .map(|(k, b, s)| {
            (k.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b).unwrap())
        })
        .collect();
    std::fs::write(path, safetensors::serialize(views, None).unwrap()).unwrap();
}

#[test]
fn bad_checkpoints_name_the_key_and_shapes() {
    let device = ug_models::default_device();
    let (config, dict, _) = load("large_like");
    let key = "encoder.layers.1.attention.k_proj.weight";
    let mut missing = dict.clone();
    missing.remove(key);
    let e = WavLm::from_state_dict(config.clone(), missing, &device).err().unwrap();
    assert_eq!(e.to_string(), format!("missing key '{key}' in the checkpoint"));

    let mut extra = dict.clone();
    extra.insert("encoder.layers.9.attention.k_proj.weight".into(), Entry { shape: vec![1], values: vec![0.0] });
    let e = WavLm::from_state_dict(config.clone(), extra, &device).err().unwrap();
    assert!(
        e.to_string().contains("unexpected key in the checkpoint: encoder.layers.9.attention.k_proj.weight"),
        "{e}"
    );

    let mut wrong = dict.clone();
    wrong.get_mut(key).unwrap().shape = vec![32, 128];
    let e = WavLm::from_state_dict(config.clone(), wrong, &device).err().unwrap();
    assert_eq!(e.to_string(), format!("'{key}' has shape [32, 128]; the configuration needs [64, 64]"));

    let mut half_norm = dict;
    half_norm.remove("encoder.pos_conv_embed.conv.parametrizations.weight.original0");
    let e = WavLm::from_state_dict(config, half_norm, &device).err().unwrap();
    assert!(e.to_string().contains("original0"), "{e}");
}

#[test]
fn chunked_features_match_the_whole_file_away_from_boundaries() {
    let device = ug_models::default_device();
    let (config, dict, io) = load("large_like");
    let model = WavLm::from_state_dict(config, dict, &device).unwrap();
    let samples = &io["input_values"].values;
    let whole = model.features_with(samples, None, 10_000, 0);
    let chunked = model.features_with(samples, None, 20, 12);
    assert_eq!(whole.len(), chunked.len());
    let worst = max_err(&whole, &chunked);
    let rms = (whole.iter().map(|x| x * x).sum::<f32>() / whole.len() as f32).sqrt();
    println!(
        "chunks of 20 frames with 12 frames of context: max |difference| {worst:.3e} (rms of the features {rms:.3})"
    );
    assert!(worst < 0.1 * rms, "{worst} vs rms {rms}");
}

#[test]
fn pytorch_checkpoints_load() {
    let device = ug_models::default_device();
    // Microsoft's layout: {"cfg": {...}, "model": state dict in the unilm names}, group-norm
    // extractor and post-LN (made from the golden Base-like model by scripts/make_wavlm_pt.py).
    let model = WavLm::open(&golden("base_like.microsoft.pt"), &device).unwrap();
    assert!(!model.config().pre_ln);
    let (_, _, io) = load("base_like");
    let worst = check(&model, &io);
    println!("base_like from a Microsoft-style .pt: {worst:.2e}");
    assert!(worst <= 1e-4);
    // A model-hub folder: config.json + pytorch_model.bin with weight_g / weight_v names.
    let model = WavLm::open(&golden("large_like.hub"), &device).unwrap();
    let (_, _, io) = load("large_like");
    let worst = check(&model, &io);
    println!("large_like from a hub folder with pytorch_model.bin: {worst:.2e}");
    assert!(worst <= 1e-4);
    // Not a checkpoint at all.
    let e = WavLm::open(&golden("README.md"), &device).err().unwrap();
    assert!(e.to_string().contains("neither safetensors nor a PyTorch checkpoint"), "{e}");
}

#[test]
fn random_large_sized_model_has_the_spec_geometry() {
    let device = ug_models::default_device();
    let mut config = WavLmConfig::large();
    // Two layers keep the test fast; widths are the real ones.
    config.layers = 2;
    let model = WavLm::random(config, 1, &device).unwrap();
    let samples: Vec<f32> = (0..64_000).map(|i| (i as f32 * 0.01).sin() * 0.1).collect();
    let f = model.features(&samples, None);
    assert_eq!(f.len(), 199 * 1024);
    assert!(f.iter().all(|v| v.is_finite()));
}

#[test]
fn half_precision_checkpoints_load() {
    let device = ug_models::default_device();
    let (config, dict, io) = load("large_like");
    let dir = tempfile::tempdir().unwrap();
    for (dtype, bits, bound) in [
        (safetensors::Dtype::F16, (|v: f32| half::f16::from_f32(v).to_bits()) as fn(f32) -> u16, 0.02),
        (safetensors::Dtype::BF16, |v: f32| half::bf16::from_f32(v).to_bits(), 0.2),
    ] {
        let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = dict
            .iter()
            .map(|(k, e)| (k.clone(), e.values.iter().flat_map(|&v| bits(v).to_le_bytes()).collect(), e.shape.clone()))
            .collect();
        let views: Vec<(String, safetensors::tensor::TensorView)> = bytes
            .iter()
            .map(|(k, b, s)| (k.clone(), safetensors::tensor::TensorView::new(dtype, s.clone(), b).unwrap()))
            .collect();
        let folder = dir.path().join(format!("{dtype:?}"));
        std::fs::create_dir_all(&folder).unwrap();
        std::fs::write(folder.join("model.safetensors"), safetensors::serialize(views, None).unwrap()).unwrap();
        std::fs::copy(golden("large_like.config.json"), folder.join("config.json")).unwrap();
        let model = WavLm::open(&folder, &device).unwrap();
        assert_eq!(model.config(), &config);
        // Rounding the weights to 11 (f16) or 8 (bf16) significant bits moves the output a little.
        let worst = check(&model, &io);
        println!("{dtype:?} weights: max |error| {worst:.2e}");
        assert!(worst < bound, "{dtype:?}: {worst}");
    }
}

#[test]
fn wavlm_configurations_that_make_no_front_end_are_refused() {
    let text = std::fs::read_to_string(golden("base_like.config.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    WavLmConfig::from_hf_json(&text).unwrap();
    let refused = |key: &str, value: serde_json::Value, words: &str| {
        let mut damaged = json.clone();
        damaged[key] = value;
        let message = match WavLmConfig::from_hf_json(&damaged.to_string()) {
            Err(WavLmError::Config(m)) => m,
            other => panic!("{key}: {other:?}"),
        };
        assert!(message.contains(words), "{key}: '{message}' lacks '{words}'");
    };
    // A stride of 0 divided by zero when counting frames; a kernel of 0 made no frame.
    refused("conv_stride", serde_json::json!([5, 2, 2, 2, 2, 2, 0]), "stride 0");
    refused("conv_kernel", serde_json::json!([0, 3, 3, 3, 3, 2, 2]), "kernel 0");
    // Sizes past any model's, and strides whose product overflows.
    refused("hidden_size", serde_json::json!(1u64 << 40), "hidden");
    refused("conv_stride", serde_json::json!([60000, 60000, 60000, 60000, 60000, 60000, 60000]), "2^20");
    refused("num_hidden_layers", serde_json::json!(0), "layers");
    refused("layer_norm_eps", serde_json::json!(-1.0), "epsilon");
}
