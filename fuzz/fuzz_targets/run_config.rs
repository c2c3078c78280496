//! Run configurations of any text: every stage's `config.toml` (and `add_skeleton.toml`), and a
//! WavLM checkpoint's `config.json` or unilm `cfg`. Each is a configuration or an error, never a
//! panic; one that validates has sizes whose derived quantities do not overflow, and writes back
//! to the same configuration. The WavLM reader is compiled in from its source file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use serde::Serialize;
use serde::de::DeserializeOwned;
use ug_config::{
    AddSkeletonConfig, DiffusionTrainConfig, DistillConfig, FgdConfig, ModelError, ReinforceConfig,
    RetargetTrainConfig, RewardTrainConfig, VqTrainConfig,
};

/// What the WavLM configuration reader returns (the loader's error has more variants).
#[derive(Debug)]
#[allow(dead_code)]
enum WavLmError {
    Config(String),
}

#[allow(dead_code)]
#[path = "../../crates/ug-models/src/wavlm/config.rs"]
mod wavlm_config;

/// Parses `text` as a `C`; when `validate` accepts it, checks it writes back to itself and
/// hands it to `derived`.
fn check<C>(text: &str, validate: fn(&C) -> Result<(), ModelError>, derived: fn(&C))
where
    C: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let Ok(config) = toml::from_str::<C>(text) else { return };
    if validate(&config).is_err() {
        return;
    }
    derived(&config);
    let written = toml::to_string(&config).expect("a validated configuration writes");
    let back: C = toml::from_str(&written).expect("a written configuration reads back");
    assert_eq!(back, config, "the configuration changed on its way through TOML");
}

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    check::<DiffusionTrainConfig>(&text, DiffusionTrainConfig::validate_stored, |c| {
        assert!(c.model.new_frames() > 0);
        assert_eq!(c.audio_dims(), c.model.audio_dim);
    });
    check::<DistillConfig>(&text, DistillConfig::validate, |c| {
        assert!(c.rounds() >= 1 && c.student_steps << c.rounds() == c.teacher_steps);
    });
    check::<RetargetTrainConfig>(&text, RetargetTrainConfig::validate, |c| {
        assert!(c.model.latent_channels() > 0);
    });
    check::<VqTrainConfig>(&text, VqTrainConfig::validate, |c| {
        assert!(c.model.code_width() > 0 && c.model.code_width() <= ug_config::MAX_DIMENSION);
    });
    check::<FgdConfig>(&text, FgdConfig::validate, |c| {
        assert!(c.encoded_frames() > 0);
        let window = vec![1.0; 3 * c.joints * 2];
        assert_eq!(c.input(&window).len(), window.len());
    });
    check::<RewardTrainConfig>(&text, RewardTrainConfig::validate, |c| {
        assert!(c.model.hidden.is_multiple_of(c.model.heads));
    });
    check::<ReinforceConfig>(&text, ReinforceConfig::validate, |_| {});
    check::<AddSkeletonConfig>(&text, AddSkeletonConfig::validate, |_| {});

    let wavlm = [
        wavlm_config::WavLmConfig::from_hf_json(&text).ok(),
        serde_json::from_str::<wavlm_config::MicrosoftConfig>(&text)
            .ok()
            .and_then(|c| wavlm_config::WavLmConfig::from_microsoft(&c).ok()),
    ];
    for c in wavlm.into_iter().flatten() {
        assert!(c.hop() > 0 && c.receptive_field() >= c.hop());
        let _ = c.frames(16_000 * 60);
    }
    let _ = wavlm_config::parse_conv_layers(&text);
});
