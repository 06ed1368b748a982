//! AdamW with its state in the open, so that a checkpoint holds everything needed to
//! resume exactly, and an optional moving average of the weights (the ones a trained
//! predictor is evaluated with, docs/model.md).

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
    /// The moving average of each variable (in `vars` order) and the share of the steps
    /// done it spans, when kept.
    average: Option<(f64, Vec<Tensor>)>,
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
        Ok(Self { vars, first, second, step: 0, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay, average: None })
    }

    /// Keeps a moving average of the weights over about the last `fraction` of the steps
    /// done: after step t, `average = d average + (1 - d) weights` with `d = 1 - 1 / (fraction
    /// t)` (0 while `fraction t <= 1`), polynomial-decay averaging, whose window grows with
    /// the run, so that a short run is not averaged over weights it has long left behind.
    /// `fraction` 0: none (the default).
    pub fn with_average(mut self, fraction: f64) -> Self {
        self.average = (fraction > 0.0).then(|| (fraction, Vec::new()));
        self
    }

    /// The old average's share at step `step` for an average over `fraction` of the steps.
    fn average_decay(fraction: f64, step: usize) -> f64 {
        1.0 - 1.0 / (fraction * step as f64).max(1.0)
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
        if let Some((fraction, average)) = &mut self.average {
            // Detached, or each step's average would hold the last one through the
            // autograd graph (a chain of every step's tensors, never freed).
            let weights = self.vars.iter().map(|(_, v)| v.as_tensor().detach());
            let decay = Self::average_decay(*fraction, self.step);
            if average.is_empty() || decay == 0.0 {
                *average = weights.map(|w| w.copy()).collect::<candle_core::Result<_>>()?;
            } else {
                for (w, avg) in weights.zip(average.iter_mut()) {
                    *avg = ((&*avg * decay)? + (w * (1.0 - decay))?)?;
                }
            }
        }
        Ok(norm)
    }

    /// Whether an average of the weights is kept.
    pub fn keeps_average(&self) -> bool {
        self.average.is_some()
    }

    /// The averaged weights by variable name (the names of the weights file), when an
    /// average is kept and a step has been taken.
    pub fn average(&self) -> Option<HashMap<String, Tensor>> {
        let (_, average) = self.average.as_ref().filter(|(_, a)| !a.is_empty())?;
        Some(self.vars.iter().zip(average).map(|((name, _), t)| (name.clone(), t.clone())).collect())
    }

    /// Restores the average saved by [`AdamW::average`]; an error names the first
    /// variable missing. Without an average kept, nothing to restore.
    pub fn load_average(&mut self, saved: &HashMap<String, Tensor>) -> Result<(), String> {
        let Some((_, average)) = &mut self.average else { return Ok(()) };
        *average = self
            .vars
            .iter()
            .map(|(name, _)| saved.get(name).cloned().ok_or_else(|| format!("the weight average has no {name}")))
            .collect::<Result<_, _>>()?;
        Ok(())
    }

    /// Swaps the weights with their average (twice: back as they were, bit for bit), so
    /// that evaluation during training sees the averaged predictor. Returns whether there
    /// was an average to swap in.
    pub fn swap_average(&mut self) -> candle_core::Result<bool> {
        let Some((_, average)) = self.average.as_mut().filter(|(_, a)| !a.is_empty()) else { return Ok(false) };
        for ((_, var), avg) in self.vars.iter().zip(average.iter_mut()) {
            let weights = var.as_tensor().detach().copy()?;
            var.set(avg)?;
            *avg = weights;
        }
        Ok(true)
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

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device};

    use super::*;

    /// The average after each step against its definition written out in f64 over the
    /// weights recorded after each step (`a_n = d_n a_(n-1) + (1 - d_n) w_n`, `d_n = 1 -
    /// 1 / max(1, f n)`: with f = 0.4, the weights themselves for two steps, then 1/6,
    /// 3/8, ...), and the swap: in, the average's values; out again, the weights bit for bit.
    #[test]
    fn the_weight_average_follows_its_definition_and_swaps_back_exactly() {
        let map = VarMap::new();
        let w = map.get(3, "w", candle_nn::Init::Const(0.5), DType::F32, &Device::Cpu).unwrap();
        let fraction = 0.4;
        let mut opt = AdamW::new(&map, 0.01).unwrap().with_average(fraction);
        assert!(opt.average().is_none(), "no average before the first step");
        let mut expected: Option<Vec<f64>> = None;
        for step in 0..8 {
            let target = Tensor::new(&[1.0f32, -2.0, 0.25 * step as f32], &Device::Cpu).unwrap();
            let loss = (&w - target).unwrap().sqr().unwrap().sum_all().unwrap();
            opt.step(&loss.backward().unwrap(), 0.1, 0.0).unwrap();
            let now: Vec<f64> = w.to_vec1::<f32>().unwrap().into_iter().map(f64::from).collect();
            let decay = 1.0 - 1.0 / (fraction * (step + 1) as f64).max(1.0);
            expected = Some(match expected {
                None => now,
                Some(a) => a.iter().zip(&now).map(|(a, w)| decay * a + (1.0 - decay) * w).collect(),
            });
        }
        let expected = expected.unwrap();
        let average = opt.average().unwrap()["w"].to_vec1::<f32>().unwrap();
        for (got, want) in average.iter().zip(&expected) {
            assert!((f64::from(*got) - want).abs() < 1e-6, "{average:?} against {expected:?}");
        }
        // No autograd graph: an average that tracked its inputs would keep every step's
        // tensors alive.
        assert!(!opt.average().unwrap()["w"].track_op(), "the average holds a graph");
        let weights = w.to_vec1::<f32>().unwrap();
        assert!(opt.swap_average().unwrap());
        assert!(!opt.average().unwrap()["w"].track_op(), "the swapped-out weights hold a graph");
        assert_eq!(w.to_vec1::<f32>().unwrap(), average);
        assert!(opt.swap_average().unwrap());
        assert_eq!(w.to_vec1::<f32>().unwrap(), weights);
        let plain = AdamW::new(&map, 0.01).unwrap();
        assert!(!plain.keeps_average() && plain.average().is_none());
    }
}
