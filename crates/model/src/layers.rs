//! Building blocks: MLPs, multi-head attention, pre-norm transformer layers, the
//! PointNet-like polyline encoder and a sinusoidal position embedding.

use candle_core::{DType, Device, Module, Tensor, D};
use candle_nn::VarBuilder;

use crate::error::Result;
use crate::linear::Linear;
use crate::norm::LayerNorm;

/// Large negative bias that masks attention scores and max-pooling.
pub(crate) const NEG: f64 = -1e9;

/// `Linear -> ReLU -> ... -> Linear` over the last dimension, optionally with a layer
/// norm before each ReLU (`Linear -> LayerNorm -> ReLU`, as MTR's polyline MLPs have a
/// batch norm there).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
    norms: Vec<LayerNorm>,
}

impl Mlp {
    /// An MLP through the given widths (`dims[0]` in, `dims.last()` out).
    pub fn new(dims: &[usize], vb: VarBuilder) -> Result<Self> {
        let layers =
            dims.windows(2).enumerate().map(|(i, w)| Linear::new(w[0], w[1], vb.pp(i))).collect::<Result<_>>()?;
        Ok(Self { layers, norms: Vec::new() })
    }

    /// The same with a layer norm (`norm{i}`) after every hidden layer, before its ReLU.
    pub fn with_norm(dims: &[usize], vb: VarBuilder) -> Result<Self> {
        let mut mlp = Self::new(dims, vb.clone())?;
        let hidden = &dims[1..dims.len().saturating_sub(1)];
        mlp.norms = hidden
            .iter()
            .enumerate()
            .map(|(i, &w)| LayerNorm::new(w, vb.pp(format!("norm{i}"))))
            .collect::<Result<_>>()?;
        Ok(mlp)
    }

    /// The two layers of a two-layer MLP without norms (what the fused PointNet takes).
    fn plain_pair(&self) -> Option<[&Linear; 2]> {
        match (self.layers.as_slice(), self.norms.is_empty()) {
            ([a, b], true) => Some([a, b]),
            _ => None,
        }
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut x = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x)?;
            if i + 1 < self.layers.len() {
                if let Some(norm) = self.norms.get(i) {
                    x = norm.forward(&x)?;
                }
                x = x.relu()?;
            }
        }
        Ok(x)
    }
}

/// Multi-head attention with an additive bias (0 where allowed, a large negative where masked).
#[derive(Debug, Clone)]
pub struct MultiHeadAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    n_heads: usize,
}

impl MultiHeadAttention {
    /// Attention of width `dim` with `n_heads` heads.
    pub fn new(dim: usize, n_heads: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            q: Linear::new(dim, dim, vb.pp("q"))?,
            k: Linear::new(dim, dim, vb.pp("k"))?,
            v: Linear::new(dim, dim, vb.pp("v"))?,
            out: Linear::new(dim, dim, vb.pp("out"))?,
            n_heads,
        })
    }

    /// # Shapes
    /// - `query`: `[batch, n_query, dim]`; `memory`: `[batch, n_key, dim]`
    /// - `bias`: broadcastable to `[batch, n_heads, n_query, n_key]` (e.g. `[batch, 1, 1, n_key]`)
    /// - returns `[batch, n_query, dim]`
    pub fn forward(&self, query: &Tensor, memory: &Tensor, bias: Option<&Tensor>) -> Result<Tensor> {
        self.forward_qkv(query, memory, memory, bias)
    }

    /// Attention with keys and values from different inputs (e.g. keys with a position
    /// embedding added, values without).
    ///
    /// # Shapes
    /// - `query`: `[batch, n_query, dim]`; `key`, `value`: `[batch, n_key, dim]`
    /// - `bias`: broadcastable to `[batch, n_heads, n_query, n_key]`
    /// - returns `[batch, n_query, dim]`
    ///
    /// On the CPU in f32 with a constant bias, the attention core (scores, softmax,
    /// weighted values, all heads) is one fused node ([`crate::fused::attention`]);
    /// elsewhere [`Self::forward_composed`].
    pub fn forward_qkv(&self, query: &Tensor, key: &Tensor, value: &Tensor, bias: Option<&Tensor>) -> Result<Tensor> {
        let constant_bias = bias.is_none_or(|b| !b.track_op());
        if !(crate::fused::fusable(&[query, key, value]) && constant_bias) {
            return self.forward_composed(query, key, value, bias);
        }
        let (q, k, v) = (self.q.forward(query)?, self.k.forward(key)?, self.v.forward(value)?);
        let out = crate::fused::attention::attention(&q, &k, &v, bias, self.n_heads)?;
        Ok(self.out.forward(&out)?)
    }

    /// [`Self::forward_qkv`] as candle's operations (any device, dtype and bias).
    ///
    /// # Shapes
    /// As [`Self::forward_qkv`].
    pub fn forward_composed(
        &self,
        query: &Tensor,
        key: &Tensor,
        value: &Tensor,
        bias: Option<&Tensor>,
    ) -> Result<Tensor> {
        let (b, nq, d) = query.dims3()?;
        let nk = key.dim(1)?;
        let h = self.n_heads;
        let dh = d / h;
        let split = |x: Tensor, n: usize| -> candle_core::Result<Tensor> {
            x.reshape((b, n, h, dh))?.transpose(1, 2)?.contiguous()
        };
        let q = split(self.q.forward(query)?, nq)?;
        let k = split(self.k.forward(key)?, nk)?;
        let v = split(self.v.forward(value)?, nk)?;
        let mut scores = (q.matmul(&k.t()?)? / (dh as f64).sqrt())?;
        if let Some(bias) = bias {
            scores = scores.broadcast_add(bias)?;
        }
        let attn = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let out = attn.matmul(&v)?.transpose(1, 2)?.reshape((b, nq, d))?;
        Ok(self.out.forward(&out)?)
    }
}

/// A pre-norm transformer layer: self-attention then a feed-forward MLP, both residual.
#[derive(Debug, Clone)]
pub struct TransformerLayer {
    norm1: LayerNorm,
    attn: MultiHeadAttention,
    norm2: LayerNorm,
    ffn: Mlp,
}

impl TransformerLayer {
    /// A layer of width `dim`, `n_heads` heads and a `4 * dim` feed-forward.
    pub fn new(dim: usize, n_heads: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            norm1: LayerNorm::new(dim, vb.pp("norm1"))?,
            attn: MultiHeadAttention::new(dim, n_heads, vb.pp("attn"))?,
            norm2: LayerNorm::new(dim, vb.pp("norm2"))?,
            ffn: Mlp::new(&[dim, 4 * dim, dim], vb.pp("ffn"))?,
        })
    }

    /// # Shapes
    /// - `x`: `[batch, n, dim]`; `bias`: broadcastable to `[batch, n_heads, n, n]`
    pub fn forward(&self, x: &Tensor, bias: Option<&Tensor>) -> Result<Tensor> {
        let h = self.norm1.forward(x)?;
        let x = (x + self.attn.forward(&h, &h, bias)?)?;
        let h = self.norm2.forward(&x)?;
        Ok((&x + self.ffn.forward(&h)?)?)
    }
}

/// Max over `dim` of `x` where `mask` is 1; rows with no valid entry give 0.
///
/// # Shapes
/// - `x`: `[..., n, c]`, `mask`: `[..., n]` (0/1 as `f32`); returns `[..., c]`
pub(crate) fn masked_max(x: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let m = mask.unsqueeze(D::Minus1)?;
    let penalty = ((1.0 - &m)? * NEG)?;
    let pooled = x.broadcast_add(&penalty)?.max(D::Minus2)?;
    let any = mask.max_keepdim(D::Minus1)?;
    Ok(pooled.broadcast_mul(&any)?)
}

/// PointNet-like polyline encoder: a per-point MLP, max-pooling, the pooled feature
/// concatenated back to every point, a second MLP, max-pooling, an output layer.
#[derive(Debug, Clone)]
pub struct PolylineEncoder {
    pre: Mlp,
    post: Mlp,
    out: Linear,
}

impl PolylineEncoder {
    /// Points of `in_dim` channels to polylines of `out_dim`, `hidden` wide inside.
    pub fn new(in_dim: usize, hidden: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            pre: Mlp::new(&[in_dim, hidden, hidden], vb.pp("pre"))?,
            post: Mlp::new(&[2 * hidden, hidden, hidden], vb.pp("post"))?,
            out: Linear::new(hidden, out_dim, vb.pp("out"))?,
        })
    }

    /// The same with a layer norm inside both per-point MLPs ([`Mlp::with_norm`]).
    pub fn with_norm(in_dim: usize, hidden: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            pre: Mlp::with_norm(&[in_dim, hidden, hidden], vb.pp("pre"))?,
            post: Mlp::with_norm(&[2 * hidden, hidden, hidden], vb.pp("post"))?,
            out: Linear::new(hidden, out_dim, vb.pp("out"))?,
        })
    }

    /// # Shapes
    /// - `points`: `[n_polylines, n_points, in_dim]`; `mask`: `[n_polylines, n_points]`
    /// - returns `[n_polylines, out_dim]` (zero for polylines without valid points)
    ///
    /// On the CPU in f32 without norms, both PointNet stages run as one fused node
    /// ([`crate::pointnet`]); elsewhere as candle's operations ([`Self::forward_composed`]).
    pub fn forward(&self, points: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (n, p, c) = points.dims3()?;
        let fusable = points.device().is_cpu() && points.dtype() == DType::F32 && n > 0 && p > 0;
        let (Some([l1, l2]), Some([l3, l4]), true) = (self.pre.plain_pair(), self.post.plain_pair(), fusable) else {
            return self.forward_composed(points, mask);
        };
        let widths = crate::pointnet::Widths { c, h: l1.weight().dim(0)? };
        let parts: Vec<Tensor> = [l1, l2, l3, l4]
            .iter()
            .flat_map(|l| [l.weight().flatten_all(), Ok(l.bias().clone())])
            .collect::<candle_core::Result<_>>()?;
        let packed = Tensor::cat(&parts, 0)?;
        let pooled = crate::pointnet::pointnet(points, mask, &packed, widths)?;
        let any = mask.max_keepdim(D::Minus1)?;
        Ok(self.out.forward(&pooled)?.broadcast_mul(&any)?)
    }

    /// [`Self::forward`] as candle's operations (any device, dtype and norms).
    ///
    /// # Shapes
    /// As [`Self::forward`].
    pub fn forward_composed(&self, points: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (_, p, _) = points.dims3()?;
        let h = self.pre.forward(points)?;
        let pooled = masked_max(&h, mask)?;
        let h = Tensor::cat(&[&h, &pooled.unsqueeze(1)?.repeat((1, p, 1))?], D::Minus1)?;
        let h = self.post.forward(&h)?;
        let pooled = masked_max(&h, mask)?;
        let any = mask.max_keepdim(D::Minus1)?;
        Ok(self.out.forward(&pooled)?.broadcast_mul(&any)?)
    }
}

/// Sinusoidal embedding of 2-D positions, `dim` wide (`dim / 4` frequencies per
/// coordinate, each as sin and cos), wavelengths from 1 m to about 1 km.
///
/// # Shapes
/// - `xy`: `[..., 2]`; returns `[..., dim]`
pub fn position_embedding(xy: &Tensor, dim: usize) -> Result<Tensor> {
    let n_freq = dim / 4;
    let freqs: Vec<f32> =
        (0..n_freq).map(|i| std::f32::consts::TAU / 1000f32.powf(i as f32 / n_freq.max(1) as f32)).collect();
    let freqs = Tensor::new(freqs.as_slice(), xy.device())?.to_dtype(xy.dtype())?;
    let mut parts = Vec::with_capacity(4);
    for c in 0..2 {
        let coord = xy.narrow(D::Minus1, c, 1)?.broadcast_mul(&freqs)?;
        parts.push(coord.sin()?);
        parts.push(coord.cos()?);
    }
    Ok(Tensor::cat(&parts, D::Minus1)?)
}

/// The additive key-padding bias of a 0/1 mask: `[batch, n]` -> `[batch, 1, 1, n]`.
pub(crate) fn key_bias(mask: &Tensor) -> Result<Tensor> {
    Ok(((1.0 - mask)? * NEG)?.unsqueeze(1)?.unsqueeze(1)?)
}

/// A 0/1 `f32` tensor from `u8` flags.
pub(crate) fn mask_tensor(flags: &[u8], shape: &[usize], device: &Device) -> Result<Tensor> {
    let values: Vec<f32> = flags.iter().map(|&f| f32::from(f)).collect();
    Ok(Tensor::from_vec(values, shape, device)?.to_dtype(DType::F32)?)
}
