//! AdamW with its state in the open, so that a checkpoint holds everything needed to
//! resume exactly.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use candle_nn::VarMap;

/// Decoupled-weight-decay Adam over the named variables of a [`VarMap`].
pub struct AdamW {
    /// Variables by name, in name order (deterministic).
    vars: Vec<(String, Var)>,
    first: Vec<Tensor>,
    second: Vec<Tensor>,
    /// Steps taken.
    pub step: usize,
    beta1: f64,
    beta2: f64,
    eps: f64,
    weight_decay: f64,
}

impl AdamW {
    /// A fresh optimizer over every variable of `map`.
    pub fn new(map: &VarMap, weight_decay: f64) -> candle_core::Result<Self> {
        let mut vars: Vec<(String, Var)> =
            map.data().lock().expect("var map lock").iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let zeros = |v: &Var| v.as_tensor().zeros_like();
        let first = vars.iter().map(|(_, v)| zeros(v)).collect::<candle_core::Result<_>>()?;
        let second = vars.iter().map(|(_, v)| zeros(v)).collect::<candle_core::Result<_>>()?;
        Ok(Self { vars, first, second, step: 0, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay })
    }

    /// One update at learning rate `lr` with the gradients `grads` (of a loss's
    /// `backward`), their global L2 norm clipped to `clip`. Returns the norm before
    /// clipping. Variables without a gradient are left as they are.
    pub fn step(&mut self, grads: &GradStore, lr: f64, clip: f64) -> candle_core::Result<f64> {
        let gs: Vec<Option<Tensor>> = self.vars.iter().map(|(_, v)| grads.get(v.as_tensor()).cloned()).collect();
        // Each gradient's squared sum on its device, read back in one transfer (one wait on
        // a GPU instead of one per variable), then summed in f64 in variable order.
        let sums: Vec<Tensor> = gs.iter().flatten().map(|g| g.sqr()?.sum_all()).collect::<candle_core::Result<_>>()?;
        let norm2: f64 = if sums.is_empty() {
            0.0
        } else {
            Tensor::stack(&sums, 0)?.to_vec1::<f32>()?.into_iter().map(f64::from).sum()
        };
        let norm = norm2.sqrt();
        let scale = if clip > 0.0 && norm > clip { clip / norm } else { 1.0 };
        self.step += 1;
        let t = self.step as i32;
        let (c1, c2) = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        for (i, g) in gs.into_iter().enumerate() {
            let Some(g) = g else { continue };
            let g = (g * scale)?;
            let var = &self.vars[i].1;
            self.first[i] = ((&self.first[i] * self.beta1)? + (&g * (1.0 - self.beta1))?)?;
            self.second[i] = ((&self.second[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?;
            let m_hat = (&self.first[i] / c1)?;
            let v_hat = (&self.second[i] / c2)?;
            let update = (m_hat / (v_hat.sqrt()? + self.eps)?)?;
            let decayed = (var.as_tensor() * (1.0 - lr * self.weight_decay))?;
            var.set(&(decayed - (update * lr)?)?)?;
        }
        Ok(norm)
    }

    /// The moments as named tensors (`first.<var>`, `second.<var>`).
    pub fn state(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (i, (name, _)) in self.vars.iter().enumerate() {
            out.insert(format!("first.{name}"), self.first[i].clone());
            out.insert(format!("second.{name}"), self.second[i].clone());
        }
        out
    }

    /// Restores the moments saved by [`AdamW::state`] and the step count.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, step: usize) -> Result<(), String> {
        for (i, (name, _)) in self.vars.iter().enumerate() {
            let get = |key: String| state.get(&key).cloned().ok_or_else(|| format!("optimizer state has no {key}"));
            self.first[i] = get(format!("first.{name}"))?;
            self.second[i] = get(format!("second.{name}"))?;
        }
        self.step = step;
        Ok(())
    }
}
