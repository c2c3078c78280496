//! The reward transformer R_ψ (SPEC §7.2): per-step rewards of a trajectory of gesture units
//! given the speech.
//!
//! Tokens interleave the speech state and the gesture unit of each of the 18 code steps,
//! [m_0, p_0, m_1, p_1, …]: m_t = Linear(audio_t) + T(t), p_t = Embedding(code_t) + T(t), with a
//! learned step embedding T. Post-LN blocks without a causal mask (x ← LN(x + Attn(x));
//! x ← LN(x + MLP(x)), exact GELU, dropout 0.1) are followed by a head over each step's pair of
//! outputs, Linear([h(m_t); h(p_t)]) → r_t. The trajectory reward is Σ_t r_t. Weights start
//! N(0, 0.02).

use crate::dropout::Dropout;
use burn::module::Module;
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::{Embedding, EmbeddingConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::gelu;
use burn::tensor::{Device, Int, Tensor, TensorData};

pub use ug_config::RewardConfig;

/// One post-LN transformer block.
#[derive(Module, Debug)]
pub struct Block {
    attn: MultiHeadAttention,
    attn_out_dropout: Dropout,
    ln1: LayerNorm,
    ff1: Linear,
    ff2: Linear,
    ff_dropout: Dropout,
    ln2: LayerNorm,
}

impl Block {
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let a = self.attn.forward(MhaInput::self_attn(x.clone())).context;
        let x = self.ln1.forward(x + self.attn_out_dropout.forward(a));
        let m = self.ff_dropout.forward(self.ff2.forward(gelu(self.ff1.forward(x.clone()))));
        self.ln2.forward(x + m)
    }
}

/// The reward transformer.
#[derive(Module, Debug)]
pub struct RewardModel {
    code_emb: Embedding,
    audio: Linear,
    time: Embedding,
    blocks: Vec<Block>,
    head: Linear,
    steps: usize,
    hidden: usize,
}

const INIT: Initializer = Initializer::Normal { mean: 0.0, std: 0.02 };

impl RewardModel {
    /// A model initialised N(0, 0.02) from the device generator.
    pub fn new(c: &RewardConfig, device: &Device) -> RewardModel {
        let lin = |i, o| LinearConfig::new(i, o).with_initializer(INIT).init(device);
        let block = || Block {
            attn: MultiHeadAttentionConfig::new(c.hidden, c.heads)
                .with_dropout(c.dropout)
                .with_initializer(INIT)
                .init(device),
            attn_out_dropout: Dropout::new(c.dropout),
            ln1: LayerNormConfig::new(c.hidden).init(device),
            ff1: lin(c.hidden, c.ff),
            ff2: lin(c.ff, c.hidden),
            ff_dropout: Dropout::new(c.dropout),
            ln2: LayerNormConfig::new(c.hidden).init(device),
        };
        RewardModel {
            code_emb: EmbeddingConfig::new(c.codes, c.hidden).with_initializer(INIT).init(device),
            audio: lin(c.audio_dim, c.hidden),
            time: EmbeddingConfig::new(c.steps, c.hidden).with_initializer(INIT).init(device),
            blocks: (0..c.blocks).map(|_| block()).collect(),
            head: lin(2 * c.hidden, 1),
            steps: c.steps,
            hidden: c.hidden,
        }
    }

    /// Per-step rewards `(batch, steps)` of speech states `(batch, steps, audio_dim)` and codes
    /// `(batch, steps)`.
    pub fn forward(&self, audio: Tensor<3>, codes: Tensor<2, Int>) -> Tensor<2> {
        let [b, t, _] = audio.dims();
        let device = audio.device();
        let steps = Tensor::<1, Int>::from_data(TensorData::new((0..t as i64).collect::<Vec<_>>(), [t]), &device)
            .reshape([1, t])
            .expand([b, t]);
        let time = self.time.forward(steps);
        let m = self.audio.forward(audio) + time.clone();
        let p = self.code_emb.forward(codes) + time;
        // [m_0, p_0, m_1, p_1, …]
        let mut x = Tensor::stack::<4>(vec![m, p], 2).reshape([b, 2 * t, self.hidden]);
        for block in &self.blocks {
            x = block.forward(x);
        }
        self.head.forward(x.reshape([b, t, 2 * self.hidden])).reshape([b, t])
    }

    /// Trajectory rewards Σ_t r_t `(batch)`.
    pub fn trajectory(&self, audio: Tensor<3>, codes: Tensor<2, Int>) -> Tensor<1> {
        let [b, _] = codes.dims();
        self.forward(audio, codes).sum_dim(1).reshape([b])
    }

    /// Code steps per trajectory.
    pub fn steps(&self) -> usize {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_model_has_the_spec_parameter_count() {
        let device = Device::flex();
        // SPEC §7.2: 8,283,649 with WavLM features, 7,570,945 with FBANK96.
        assert_eq!(RewardModel::new(&RewardConfig::paper(1024, 512), &device).num_params(), 8_283_649);
        let m = RewardModel::new(&RewardConfig::paper(96, 512), &device);
        assert_eq!(m.num_params(), 7_570_945);
        let audio = Tensor::<3>::zeros([2, 18, 96], &device);
        let codes = Tensor::<2, Int>::zeros([2, 18], &device);
        assert_eq!(m.forward(audio.clone(), codes.clone()).dims(), [2, 18]);
        assert_eq!(m.trajectory(audio, codes).dims(), [2]);
    }
}
