//! `unigesture import reference`: the reference implementation's released models
//! (YoungSeng/UnifiedGesture) as a normal run with `profile = "compat"`.
//!
//! The files are read where the reference's README puts them, relative to the folder given (the
//! reference's checkout, or a folder laid out like it):
//!
//! ```text
//! diffusion_latent/experiments/<run>/ckpt/diffusion_epoch_1.pt    the denoiser (any *.pt there)
//! diffusion_latent/wavlm_cache/WavLM-Large.pt                     Microsoft's WavLM-Large
//! codebook/result/train_codebook_upper_lower_root_downsample2/codebook_checkpoint_best.bin
//! retargeting/my_model_new_3/models/topology{0,1}/16000/{auto_encoder,static_encoder,height}.pt
//! retargeting/datasets/Mixamo_new_2/mean_var/{Trinity,ZEGGS}_{mean,var}.npy
//! retargeting/datasets/Mixamo_new_2/std_bvhs/{Trinity,ZEGGS}.bvh
//! ```
//!
//! The run written (`OUT/`, a diffusion run) holds the denoiser, the upper-body VQ-VAE
//! (`OUT/vqvae/`, the codebook's `VQVAE_1`) and the retargeting run (`OUT/retarget/`, topology0 =
//! Trinity, topology1 = ZEGGS), each as safetensors weights beside its TOML configuration.
//! Every problem found is reported, one line per file, before anything is written; the run is
//! written beside `OUT` and renamed into place when complete.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use ug_models::RunProfile;
use ug_models::checkpoint::{StateDict, read_npy, read_pytorch};
use ug_models::reference::{self, VqPart};
use ug_models::retarget::{RetargetModel, SkeletonSpec};
use ug_motion::{ProfileSet, ReadOptions, Units, read_bvh};

use crate::diffusion::DiffusionTrainConfig;
use crate::features::{FeatureSpec, WavLmFeatures};
use crate::retarget::{LossWeights, RetargetTrainConfig};
use crate::run::{RunDir, RunError, RunMeta};
use crate::vq::VqTrainConfig;

/// Where the reference keeps the diffusion checkpoint's folders.
pub const DIFFUSION_DIR: &str = "diffusion_latent/experiments";
/// The released diffusion checkpoint's folder and name (the README's quick start).
pub const DIFFUSION_FILE: &str = "diffusion_latent/experiments/256_seed_6_aux_model001700000_reinforce_diffusion_onlydiff_gradnorm0.1_lr1e-7_max0_seed0/ckpt/diffusion_epoch_1.pt";
/// WavLM-Large, where the reference reads it.
pub const WAVLM_FILE: &str = "diffusion_latent/wavlm_cache/WavLM-Large.pt";
/// The codebook checkpoint.
pub const CODEBOOK_FILE: &str =
    "codebook/result/train_codebook_upper_lower_root_downsample2/codebook_checkpoint_best.bin";
/// The retargeting network's folder.
pub const RETARGET_DIR: &str = "retargeting/my_model_new_3/models";
/// The dataset folder with the statistics and the skeleton files.
pub const DATASET_DIR: &str = "retargeting/datasets/Mixamo_new_2";
/// The epoch the reference's demo loads.
pub const RETARGET_EPOCH: &str = "16000";

/// The reference's skeletons in topology order: (its name, this project's profile).
pub const SKELETONS: [(&str, &str); 2] = [("Trinity", "trinity"), ("ZEGGS", "zeggs")];

/// Upper-body channels of the 112-d latent the codebook quantises: nodes 2–5 of 16 channels.
pub const UPPER: [usize; 2] = [32, 96];

/// What to import.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The reference's folder (or one laid out like it).
    pub dir: PathBuf,
    /// The run to write.
    pub out: PathBuf,
    /// Self-attention heads of the denoiser (the released model: 4; the shapes cannot tell).
    pub heads: usize,
    /// The diffusion checkpoint (default: the released file, else the only `.pt` under
    /// `diffusion_latent/experiments/*/ckpt/`).
    pub diffusion: Option<PathBuf>,
    /// The WavLM checkpoint (default: `diffusion_latent/wavlm_cache/WavLM-Large.pt`).
    pub wavlm: Option<PathBuf>,
}

/// Why an import failed: every problem found, one per line.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The released files are missing or unusable.
    #[error("{}", .0.join("\n"))]
    Files(Vec<String>),
    /// The run could not be written.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// What an import wrote.
#[derive(Clone, Debug)]
pub struct ImportReport {
    /// The run.
    pub out: PathBuf,
    /// Parameters of the denoiser, the VQ-VAE and the retargeting networks.
    pub parameters: [usize; 3],
    /// Checkpoint keys the networks do not use (file, key).
    pub unused: Vec<(PathBuf, String)>,
    /// The speech features the run expects.
    pub features: FeatureSpec,
}

/// Collects one line per problem.
#[derive(Default)]
struct Problems(Vec<String>);

impl Problems {
    fn check<T>(&mut self, r: Result<T, impl std::fmt::Display>) -> Option<T> {
        r.map_err(|e| self.0.extend(e.to_string().lines().map(str::to_string))).ok()
    }

    fn missing(&mut self, path: &Path, what: &str) -> Option<PathBuf> {
        if path.is_file() {
            Some(path.to_path_buf())
        } else {
            self.0.push(format!("{}: not found ({what})", path.display()));
            None
        }
    }
}

/// The diffusion checkpoint: the released file, or the only `.pt` in an experiment's `ckpt/`.
fn find_diffusion(dir: &Path) -> Result<PathBuf, String> {
    let released = dir.join(DIFFUSION_FILE);
    if released.is_file() {
        return Ok(released);
    }
    let mut found = Vec::new();
    if let Ok(runs) = std::fs::read_dir(dir.join(DIFFUSION_DIR)) {
        for run in runs.filter_map(Result::ok) {
            if let Ok(files) = std::fs::read_dir(run.path().join("ckpt")) {
                found.extend(
                    files.filter_map(Result::ok).map(|f| f.path()).filter(|p| p.extension().is_some_and(|e| e == "pt")),
                );
            }
        }
    }
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(format!("{}: not found (the diffusion model; or pass --diffusion FILE)", released.display())),
        _ => Err(format!(
            "{}: {} diffusion checkpoints ({}); pass --diffusion FILE",
            dir.join(DIFFUSION_DIR).display(),
            found.len(),
            found.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )),
    }
}

/// One skeleton's spec from the reference's skeleton file (its kept joints' OFFSETs, the static
/// encoder's input) and `height.pt`.
fn skeleton_spec(std_bvh: &Path, profile: &str, height: Option<f64>) -> Result<SkeletonSpec, String> {
    let profile = ProfileSet::builtin().resolve(profile).map_err(|e| e.to_string())?;
    let file = read_bvh(std_bvh, &ReadOptions { units: Some(Units::Centimeters), up: Some(ug_motion::UpAxis::Y) })
        .map_err(|e| e.to_string())?;
    let kept = ug_motion::ops::apply_profile(&file.motion, &profile)
        .map_err(|e| format!("{}: {e} (not the reference's {} skeleton)", std_bvh.display(), profile.name))?;
    let skeleton = kept.skeleton();
    let offsets: Vec<[f64; 3]> = skeleton.joints().iter().map(|j| [j.offset.x, j.offset.y, j.offset.z]).collect();
    let height = match height {
        Some(h) => h,
        None => profile.height(skeleton).map_err(|e| format!("{}: {e}", std_bvh.display()))?,
    };
    Ok(SkeletonSpec {
        name: profile.name.clone(),
        profile: profile.clone(),
        parents: skeleton.parent_array(),
        offsets,
        height,
    })
}

/// One statistics file: `(channels, 1)` or `(channels,)` float values.
fn statistics(path: &Path, channels: usize) -> Result<Vec<f32>, String> {
    let e = read_npy(path).map_err(|e| e.to_string())?;
    if e.values.len() != channels || e.shape.iter().filter(|&&d| d != 1).count() > 1 {
        return Err(format!("{}: shape {:?}, expected ({channels}, 1)", path.display(), e.shape));
    }
    if path.to_string_lossy().ends_with("_var.npy") && e.values.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return Err(format!("{}: a standard deviation is not positive", path.display()));
    }
    Ok(e.values)
}

fn one_value(path: &Path) -> Result<f64, String> {
    let dict = read_pytorch(path, None).map_err(|e| e.to_string())?;
    match dict.values().next() {
        Some(e) if dict.len() == 1 && e.values.len() == 1 => Ok(f64::from(e.values[0])),
        _ => Err(format!("{}: expected one (1, 1) tensor", path.display())),
    }
}

/// The retargeting networks, statistics and skeletons of both topologies.
struct Retarget {
    config: RetargetTrainConfig,
    specs: Vec<SkeletonSpec>,
    stats: Vec<(Vec<f32>, Vec<f32>)>,
    model: RetargetModel,
}

fn import_retarget(dir: &Path, p: &mut Problems, device: &Device) -> Option<Retarget> {
    let mut nets = Vec::new();
    let (mut specs, mut stats, mut config) = (Vec::new(), Vec::new(), None);
    for (i, (theirs, ours)) in SKELETONS.iter().enumerate() {
        let folder = dir.join(RETARGET_DIR).join(format!("topology{i}")).join(RETARGET_EPOCH);
        let data = dir.join(DATASET_DIR);
        let what = format!("topology{i} = {theirs}");
        let ae_file = p.missing(&folder.join("auto_encoder.pt"), &format!("retargeting network, {what}"));
        let st_file = p.missing(&folder.join("static_encoder.pt"), &format!("static encoder, {what}"));
        let bvh = p.missing(&data.join("std_bvhs").join(format!("{theirs}.bvh")), &format!("{theirs} skeleton"));
        let c = ProfileSet::builtin().resolve(ours).map_or(0, |pr| 4 * (pr.joints.len() - 1) + 3);
        let stat = |kind: &str| format!("{theirs}'s per-channel {kind}, ({c}, 1) float32");
        let mean = p.missing(&data.join("mean_var").join(format!("{theirs}_mean.npy")), &stat("mean"));
        let std = p.missing(&data.join("mean_var").join(format!("{theirs}_var.npy")), &stat("standard deviation"));
        let height_file = folder.join("height.pt");
        let height = if height_file.is_file() { p.check(one_value(&height_file)) } else { None };
        let spec = bvh.and_then(|b| p.check(skeleton_spec(&b, ours, height)));
        let ae = ae_file.as_ref().and_then(|f| p.check(read_pytorch(f, None)));
        let st = st_file.as_ref().and_then(|f| p.check(read_pytorch(f, None)));
        let channels = spec.as_ref().map(SkeletonSpec::channels);
        let mean = mean.zip(channels).and_then(|(f, c)| p.check(statistics(&f, c)));
        let std = std.zip(channels).and_then(|(f, c)| p.check(statistics(&f, c)));
        if let (Some(spec), Some(ae), Some(st), Some(ae_file), Some(st_file)) = (&spec, &ae, &st, &ae_file, &st_file)
            && let Some((n, c)) = p.check(reference::load_retarget(ae, st, spec, (ae_file, st_file), device))
        {
            if config.as_ref().is_some_and(|old: &ug_models::retarget::RetargetConfig| *old != c) {
                p.0.push(format!("{}: its sizes differ from topology0's", ae_file.display()));
            }
            config = Some(c);
            nets.push(n);
        }
        if let (Some(spec), Some(mean), Some(std)) = (spec, mean, std) {
            specs.push(spec);
            stats.push((mean, std));
        }
    }
    let model = config?;
    if nets.len() != SKELETONS.len() || specs.len() != SKELETONS.len() {
        return None;
    }
    let mut train = RetargetTrainConfig::preset("paper", "")?;
    train.model = model;
    train.weights = LossWeights { rec: 5.0, latent: 2.5, ee: 50.0, adv: 1.0, align: 0.0, ee_pos: 0.0 };
    train.quaternion_std_floor = 0.0;
    train.root_std_floor = 0.0;
    train.profile = RunProfile::Compat;
    train.corpus = "reference".into();
    Some(Retarget { config: train, specs, stats, model: RetargetModel { skeletons: nets } })
}

/// Imports the reference's released models (see the module documentation).
pub fn import_reference(options: &ImportOptions) -> Result<ImportReport, ImportError> {
    let dir = &options.dir;
    let device = ug_models::default_device();
    let mut p = Problems::default();
    if !dir.is_dir() {
        return Err(ImportError::Files(vec![format!("{}: not a folder", dir.display())]));
    }
    let occupied = std::fs::read_dir(&options.out).map(|mut d| d.next().is_some()).unwrap_or(false);
    if occupied || options.out.is_file() {
        return Err(ImportError::Files(vec![format!(
            "{}: exists and is not an empty folder; choose another",
            options.out.display()
        )]));
    }

    // The denoiser.
    let diffusion_file = match &options.diffusion {
        Some(f) => p.missing(f, "the diffusion model"),
        None => p.check(find_diffusion(dir)),
    };
    let dict = diffusion_file.as_ref().and_then(|f| p.check(read_pytorch(f, None)));
    let denoiser = match (&dict, &diffusion_file) {
        (Some(d), Some(f)) => p.check(reference::load_denoiser(d, options.heads, f, &device)),
        _ => None,
    };

    // WavLM: its width must be the denoiser's audio input.
    let wavlm_file = options.wavlm.clone().unwrap_or_else(|| dir.join(WAVLM_FILE));
    let wavlm = p
        .missing(&wavlm_file, "WavLM-Large, from Microsoft; or pass --wavlm FILE")
        .and_then(|f| p.check(WavLmFeatures::open(&f, None, Some(false))));
    if let (Some(w), Some((_, c, _))) = (&wavlm, &denoiser)
        && w.spec().dims() != c.audio_dim
    {
        p.0.push(format!(
            "{}: {}-d features, but the denoiser's 'WavEncoder.audio_feature_map.weight' takes {}",
            wavlm_file.display(),
            w.spec().dims(),
            c.audio_dim
        ));
    }

    // The codebook's upper-body VQ-VAE.
    let codebook_file = p.missing(&dir.join(CODEBOOK_FILE), "the VQ-VAE");
    let vq = codebook_file.as_ref().and_then(|f| {
        let dict: StateDict = p.check(read_pytorch(f, Some("model_dict")))?;
        p.check(reference::load_vq(&dict, VqPart::Upper, f, &device))
    });
    if let Some((_, _, c)) = &vq
        && c.channels != UPPER[1] - UPPER[0]
    {
        p.0.push(format!(
            "{}: VQVAE_1 takes {} channels, expected {} (the upper body of the 112-d latent)",
            dir.join(CODEBOOK_FILE).display(),
            c.channels,
            UPPER[1] - UPPER[0]
        ));
    }

    let retarget = import_retarget(dir, &mut p, &device);
    if let (Some(r), Some((_, c, _))) = (&retarget, &denoiser) {
        let l = r.config.model.latent_channels();
        if c.x_dim != 3 * l + 27 {
            p.0.push(format!(
                "{}: the denoiser's 'input_process.poseEmbedding.weight' reads {} values per frame; a {l}-channel latent needs {}",
                diffusion_file.as_ref().map_or(String::new(), |f| f.display().to_string()),
                c.x_dim,
                3 * l + 27
            ));
        }
    }
    if !p.0.is_empty() {
        return Err(ImportError::Files(p.0));
    }
    let (Some((denoiser, model_config, unused)), Some(wavlm), Some((vq_net, book, vq_config)), Some(retarget)) =
        (denoiser, wavlm, vq, retarget)
    else {
        return Err(ImportError::Files(vec!["the released files could not be read".into()]));
    };
    let diffusion_file = diffusion_file.unwrap_or_default();

    // Write the run into a folder beside OUT, renamed into place when complete: retargeting,
    // VQ-VAE, then the diffusion run naming them.
    let parent = match options.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|source| RunError::Io { path: parent.clone(), source })?;
    let staging = tempfile::Builder::new()
        .prefix(".import-")
        .tempdir_in(&parent)
        .map_err(|source| RunError::Io { path: parent.clone(), source })?;
    let out = RunDir::new(staging.path())?;
    let rt = RunDir::new(staging.path().join("retarget"))?;
    rt.write_toml("config.toml", &retarget.config)?;
    rt.write_json("skeletons.json", &retarget.specs)?;
    rt.write_json("meta.json", &RunMeta::now("retarget", 0))?;
    let stats_dir = rt.path.join("stats");
    std::fs::create_dir_all(&stats_dir).map_err(|source| RunError::Io { path: stats_dir.clone(), source })?;
    for (spec, (mean, std)) in retarget.specs.iter().zip(&retarget.stats) {
        let c = spec.channels();
        rt.write_tensors(
            &format!("stats/{}.safetensors", spec.name),
            &[("mean", vec![c], mean), ("std", vec![c], std)],
            "per-channel mean and standard deviation (the reference's mean_var files)",
        )?;
    }
    crate::weights::export(&retarget.model, &rt, 0)?;

    let vq_dir = RunDir::new(staging.path().join("vqvae"))?;
    let vq_train = VqTrainConfig {
        model: vq_config.clone(),
        latents: String::new(),
        upper: UPPER,
        node_channels: 16,
        window: 30,
        stride: 1,
        batch_size: 1,
        learning_rate: 3e-5,
        betas: [0.9, 0.999],
        alpha1: 1.0,
        alpha2: 1.0,
        beta: 0.02,
        steps: 0,
        checkpoint_every: 1,
        keep_checkpoints: 1,
        seed: 0,
    };
    vq_dir.write_toml("config.toml", &vq_train)?;
    vq_dir.write_json("meta.json", &RunMeta::now("vqvae", 0))?;
    crate::weights::export(&vq_net, &vq_dir, 0)?;
    let (codes, width) = (book.codes, book.width);
    vq_dir.write_tensors(
        "codebook.safetensors",
        &[
            ("vectors", vec![codes, width], &book.vectors),
            ("sum", vec![codes, width], &book.sum),
            ("count", vec![codes], &book.count),
        ],
        "codebook",
    )?;

    let features = wavlm.spec();
    let x_dim = model_config.x_dim;
    let mut config = DiffusionTrainConfig::preset("paper", x_dim, features.dims())
        .ok_or_else(|| ImportError::Files(vec!["no paper preset".into()]))?;
    config.model = model_config;
    config.model.profile = RunProfile::Compat;
    config.features = features.clone();
    config.corpus = "reference".into();
    config.latents = String::new();
    config.retarget_run = "retarget".into();
    out.write_toml("config.toml", &config)?;
    out.write_json("meta.json", &RunMeta::now("diffusion", 0))?;
    let a = features.dims();
    out.write_tensors(
        "audio_stats.safetensors",
        &[("mean", vec![a], &vec![0.0; a]), ("std", vec![a], &vec![1.0; a])],
        "the reference feeds WavLM features as they are",
    )?;
    out.write_tensors("x0_mean.safetensors", &[("mean", vec![x_dim], &vec![0.0; x_dim])], "compat seeds with zeros")?;
    crate::weights::export(&denoiser, &out, 0)?;
    if options.out.is_dir() {
        std::fs::remove_dir(&options.out).map_err(|source| RunError::Io { path: options.out.clone(), source })?;
    }
    let staged = staging.keep();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&staged, std::fs::Permissions::from_mode(0o755))
            .map_err(|source| RunError::Io { path: staged.clone(), source })?;
    }
    std::fs::rename(&staged, &options.out).map_err(|source| RunError::Io { path: options.out.clone(), source })?;
    let parameters = [
        burn::module::Module::num_params(&denoiser),
        burn::module::Module::num_params(&vq_net),
        burn::module::Module::num_params(&retarget.model),
    ];
    Ok(ImportReport {
        out: options.out.clone(),
        parameters,
        unused: unused.into_iter().map(|k| (diffusion_file.clone(), k)).collect(),
        features,
    })
}
