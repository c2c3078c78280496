//! The per-skeleton networks of the retargeting model (SPEC §4.3–4.6).

use burn::module::Module;
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::tensor::activation::{leaky_relu, sigmoid};
use burn::tensor::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use super::RetargetConfig;
use super::graph::SkeletonGraph;
use super::layers::{ChannelMap, SkeletalConv, SkeletalLinear, pool_matrix, unpool_matrix, upsample2};

const SLOPE: f64 = 0.2;

/// The static encoder's outputs: the raw offsets and their two encodings.
#[derive(Clone, Debug)]
pub struct Statics {
    /// `(batch, 3·J)`: offsets in node order.
    pub raw: Tensor<2>,
    /// `(batch, level-1 nodes · 6)`.
    pub level1: Tensor<2>,
    /// `(batch, level-1 nodes · 12)`, computed but unused by the other networks (SPEC Q19).
    pub level2: Tensor<2>,
}

/// E^static: offsets → per-level skeleton encodings.
#[derive(Module, Debug)]
pub struct StaticEncoder {
    l0: SkeletalLinear,
    pool: ChannelMap,
    l1: SkeletalLinear,
}

impl StaticEncoder {
    /// Builds the encoder for a skeleton graph.
    pub fn new(g: &SkeletonGraph, c: &RetargetConfig, rng: &mut ChaCha8Rng, dev: &Device) -> StaticEncoder {
        let [c0, c1, c2] = c.static_channels;
        let (n0, n1) = (g.nodes0(), g.nodes1());
        StaticEncoder {
            l0: SkeletalLinear::new(&g.neighbours0, c0, c1, rng, dev),
            pool: ChannelMap::new(pool_matrix(&g.pool1.groups, n0, c1), n1 * c1, n0 * c1, dev),
            l1: SkeletalLinear::new(&g.neighbours1, c1, c2, rng, dev),
        }
    }

    /// `(batch, 3·J)` offsets in node order → [`Statics`].
    pub fn forward(&self, raw: Tensor<2>) -> Statics {
        let level1 = leaky_relu(self.pool.forward_vec(self.l0.forward(raw.clone())), SLOPE);
        let level2 = leaky_relu(self.l1.forward(level1.clone()), SLOPE);
        Statics { raw, level1, level2 }
    }
}

fn offset_term(lin: &SkeletalLinear, s: Tensor<2>) -> Tensor<3> {
    (lin.forward(s) / 100.0).unsqueeze_dim(2)
}

/// E^dyn: normalised motion → primal latent, ×4 temporal downsampling.
#[derive(Module, Debug)]
pub struct Encoder {
    conv0: SkeletalConv,
    off0: SkeletalLinear,
    pool1: ChannelMap,
    conv1: SkeletalConv,
    off1: SkeletalLinear,
    pool2: ChannelMap,
}

impl Encoder {
    /// Builds the encoder for a skeleton graph.
    pub fn new(g: &SkeletonGraph, c: &RetargetConfig, rng: &mut ChaCha8Rng, dev: &Device) -> Encoder {
        let [m0, m1, m2] = c.motion_channels;
        let [s0, s1, _] = c.static_channels;
        let (n0, n1) = (g.nodes0(), g.nodes1());
        let (k, pad) = (c.kernel, (c.kernel - 1) / 2);
        Encoder {
            conv0: SkeletalConv::new(&g.neighbours0, (m0, m1), (k, 2, pad), true, rng, dev),
            off0: SkeletalLinear::new(&g.neighbours0, s0, m1, rng, dev),
            pool1: ChannelMap::new(pool_matrix(&g.pool1.groups, n0, m1), n1 * m1, n0 * m1, dev),
            conv1: SkeletalConv::new(&g.neighbours1, (m1, m2), (k, 2, pad), true, rng, dev),
            off1: SkeletalLinear::new(&g.neighbours1, s1, m2, rng, dev),
            pool2: ChannelMap::new(pool_matrix(&g.pool2.groups, n1, m2), g.pool2.groups.len() * m2, n1 * m2, dev),
        }
    }

    /// `(batch, channels, time)` with time a multiple of 4 → `(batch, 7·c, time/4)`.
    pub fn forward(&self, motion: Tensor<3>, s: &Statics) -> Tensor<3> {
        let [batch, _, time] = motion.dims();
        let padded = Tensor::cat(vec![motion.clone(), Tensor::zeros([batch, 1, time], &motion.device())], 1);
        let h = self.conv0.forward(padded) + offset_term(&self.off0, s.raw.clone());
        let h = leaky_relu(self.pool1.forward(h), SLOPE);
        let h = self.conv1.forward(h) + offset_term(&self.off1, s.level1.clone());
        leaky_relu(self.pool2.forward(h), SLOPE)
    }
}

/// D_X: primal latent → normalised motion of skeleton X, ×4 temporal upsampling.
#[derive(Module, Debug)]
pub struct Decoder {
    unpool2: ChannelMap,
    conv0: SkeletalConv,
    off0: SkeletalLinear,
    unpool1: ChannelMap,
    conv1: SkeletalConv,
    off1: SkeletalLinear,
    channels: usize,
}

impl Decoder {
    /// Builds the decoder for a skeleton graph.
    pub fn new(g: &SkeletonGraph, c: &RetargetConfig, channels: usize, rng: &mut ChaCha8Rng, dev: &Device) -> Decoder {
        let [m0, m1, m2] = c.motion_channels;
        let [s0, s1, _] = c.static_channels;
        let (n0, n1, n2) = (g.nodes0(), g.nodes1(), g.pool2.groups.len());
        let (k, pad) = (c.kernel, (c.kernel - 1) / 2);
        Decoder {
            unpool2: ChannelMap::new(unpool_matrix(&g.pool2.groups, n1, m2), n1 * m2, n2 * m2, dev),
            conv0: SkeletalConv::new(&g.neighbours1, (m2, m1), (k, 1, pad), true, rng, dev),
            off0: SkeletalLinear::new(&g.neighbours1, s1, m1, rng, dev),
            unpool1: ChannelMap::new(unpool_matrix(&g.pool1.groups, n0, m1), n0 * m1, n1 * m1, dev),
            conv1: SkeletalConv::new(&g.neighbours0, (m1, m0), (k, 1, pad), true, rng, dev),
            off1: SkeletalLinear::new(&g.neighbours0, s0, m0, rng, dev),
            channels,
        }
    }

    /// `(batch, 7·c, time/4)` → `(batch, channels, time)`.
    pub fn forward(&self, latent: Tensor<3>, s: &Statics) -> Tensor<3> {
        let h = self.unpool2.forward(upsample2(latent));
        let h = leaky_relu(self.conv0.forward(h) + offset_term(&self.off0, s.level1.clone()), SLOPE);
        let h = self.unpool1.forward(upsample2(h));
        let h = self.conv1.forward(h) + offset_term(&self.off1, s.raw.clone());
        h.narrow(1, 0, self.channels)
    }
}

/// Dis_X: a patch discriminator on local joint positions (training only).
#[derive(Module, Debug)]
pub struct Discriminator {
    conv0: SkeletalConv,
    norm: BatchNorm,
    pool1: ChannelMap,
    conv1: SkeletalConv,
    pool2: ChannelMap,
}

impl Discriminator {
    /// Builds the discriminator for a skeleton graph.
    pub fn new(g: &SkeletonGraph, c: &RetargetConfig, rng: &mut ChaCha8Rng, dev: &Device) -> Discriminator {
        let [d0, d1, d2] = c.disc_channels;
        let (n0, n1) = (g.nodes0(), g.nodes1());
        let k = c.kernel;
        Discriminator {
            conv0: SkeletalConv::new(&g.neighbours0, (d0, d1), (k, 2, (k - 1) / 2), false, rng, dev),
            norm: BatchNormConfig::new(n0 * d1).init(dev),
            pool1: ChannelMap::new(pool_matrix(&g.pool1.groups, n0, d1), n1 * d1, n0 * d1, dev),
            conv1: SkeletalConv::new(&g.neighbours1, (d1, d2), (k + 1, 2, 0), true, rng, dev),
            pool2: ChannelMap::new(
                pool_matrix(&g.pool_disc.groups, n1, d2),
                g.pool_disc.groups.len() * d2,
                n1 * d2,
                dev,
            ),
        }
    }

    /// `(batch, 3·J, time)` local positions in node order → patch probabilities.
    pub fn forward(&self, positions: Tensor<3>) -> Tensor<3> {
        let h = self.norm.forward(self.conv0.forward(positions));
        let h = leaky_relu(self.pool1.forward(h), SLOPE);
        sigmoid(self.pool2.forward(self.conv1.forward(h)))
    }
}

/// The generator networks of one skeleton.
#[derive(Module, Debug)]
pub struct SkeletonNets {
    /// E^static.
    pub statics: StaticEncoder,
    /// E^dyn.
    pub encoder: Encoder,
    /// D.
    pub decoder: Decoder,
}

impl SkeletonNets {
    /// The three networks of a skeleton graph whose motion has `channels` channels, drawn from
    /// `rng` in this order: static encoder, encoder, decoder.
    pub fn new(
        g: &SkeletonGraph,
        c: &RetargetConfig,
        channels: usize,
        rng: &mut ChaCha8Rng,
        dev: &Device,
    ) -> SkeletonNets {
        SkeletonNets {
            statics: StaticEncoder::new(g, c, rng, dev),
            encoder: Encoder::new(g, c, rng, dev),
            decoder: Decoder::new(g, c, channels, rng, dev),
        }
    }
}
