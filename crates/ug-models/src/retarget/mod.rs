//! The skeleton-aware retargeting network (SPEC §4): per skeleton a static encoder, a dynamic
//! encoder and a decoder around a shared primal latent (7 nodes × c channels at a quarter of the
//! motion rate), plus a discriminator for training.

pub mod graph;
pub mod layers;
pub mod nets;

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use ug_motion::{Profile, Skeleton};

pub use graph::{GlobalRule, GraphError, SkeletonGraph, build_graph};
pub use nets::{Decoder, Discriminator, Encoder, SkeletonNets, StaticEncoder, Statics};

pub use ug_config::RetargetConfig;

/// What the networks need to know about one skeleton: its profile, rest offsets and height.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonSpec {
    /// The profile's name.
    pub name: String,
    /// The profile.
    pub profile: Profile,
    /// Parent of each joint (−1 for the root).
    pub parents: Vec<i64>,
    /// Unified rest offsets (cm).
    pub offsets: Vec<[f64; 3]>,
    /// Skeleton height h (cm).
    pub height: f64,
}

impl SkeletonSpec {
    /// The skeleton (joints named as the profile names them).
    pub fn skeleton(&self) -> Result<Skeleton, crate::ModelError> {
        Skeleton::from_parts(&self.profile.joints, &self.parents, &self.offsets).map_err(|e| self.error(e))
    }

    fn error(&self, e: impl std::fmt::Display) -> crate::ModelError {
        crate::ModelError::Skeleton { name: self.name.clone(), message: e.to_string() }
    }

    /// Channels of the per-edge representation.
    pub fn channels(&self) -> usize {
        4 * (self.parents.len() - 1) + 3
    }

    /// The graph of this skeleton.
    pub fn graph(&self, config: &RetargetConfig) -> Result<SkeletonGraph, crate::ModelError> {
        let skeleton = self.skeleton()?;
        build_graph(&skeleton, &self.profile, config.neighbour_distance, config.global_rule).map_err(|e| self.error(e))
    }

    /// End-effector joint indices (left foot, right foot, head, left hand, right hand).
    pub fn end_effectors(&self) -> Result<[usize; 5], crate::ModelError> {
        let s = self.skeleton()?;
        self.profile.end_effector_indices(&s).map_err(|e| self.error(e))
    }

    /// The static encoder's input for these offsets: joint 1…J−1 then the root (edge-aligned,
    /// the paper's pairing), flattened, as a `(1, 3·J)` tensor.
    pub fn static_input(offsets: &[[f64; 3]], device: &Device) -> Tensor<2> {
        let j = offsets.len();
        let ordered: Vec<f32> = offsets[1..].iter().chain(&offsets[..1]).flat_map(|o| o.map(|x| x as f32)).collect();
        Tensor::from_data(TensorData::new(ordered, [1, 3 * j]), device)
    }
}

/// The generator of all skeletons.
#[derive(Module, Debug)]
pub struct RetargetModel {
    /// One per skeleton, in the order of the specs.
    pub skeletons: Vec<SkeletonNets>,
}

/// The discriminators of all skeletons.
#[derive(Module, Debug)]
pub struct Discriminators {
    /// One per skeleton.
    pub skeletons: Vec<Discriminator>,
}

impl RetargetModel {
    /// Builds the generator with weights from `seed`.
    pub fn new(
        config: &RetargetConfig,
        specs: &[SkeletonSpec],
        seed: u64,
        device: &Device,
    ) -> Result<RetargetModel, crate::ModelError> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut skeletons = Vec::with_capacity(specs.len());
        for spec in specs {
            let g = spec.graph(config)?;
            skeletons.push(SkeletonNets::new(&g, config, spec.channels(), &mut rng, device));
        }
        Ok(RetargetModel { skeletons })
    }
}

impl Discriminators {
    /// Builds the discriminators with weights from `seed`.
    pub fn new(
        config: &RetargetConfig,
        specs: &[SkeletonSpec],
        seed: u64,
        device: &Device,
    ) -> Result<Discriminators, crate::ModelError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD15C);
        let skeletons = specs
            .iter()
            .map(|spec| Ok(Discriminator::new(&spec.graph(config)?, config, &mut rng, device)))
            .collect::<Result<Vec<_>, crate::ModelError>>()?;
        Ok(Discriminators { skeletons })
    }
}

/// The skeleton specs of a corpus (profile, parents, rest offsets, height), in index order.
pub fn corpus_specs(corpus: &ug_data::Corpus) -> Vec<SkeletonSpec> {
    corpus
        .index
        .skeletons
        .iter()
        .map(|s| SkeletonSpec {
            name: s.name.clone(),
            profile: s.profile.clone(),
            parents: s.parents.clone(),
            offsets: s.offsets.clone(),
            height: s.height_cm,
        })
        .collect()
}
