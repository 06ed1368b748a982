//! AdamW with its state in the open, so that a checkpoint holds everything needed to
//! resume exactly, and an optional moving average of the weights (the ones a trained
//! predictor is evaluated with, docs/model.md).
//!
//! On the CPU (f32) each variable's update, its share of the gradient norm and of the
//! average are one loop over its values ([`cpu`]); elsewhere they are composed from
//! candle's operations. Both give the same numbers.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use candle_nn::VarMap;
use rayon::prelude::*;

mod cpu;

/// One variable's first and second moments.
enum Moments {
    /// Of a CPU `f32` variable: plain values, updated in place by [`cpu::update`].
    Host(Vec<f32>, Vec<f32>),
    /// Elsewhere: tensors on the variable's device, replaced at each step.
    Tensors(Tensor, Tensor),
}

impl Moments {
    /// Zero moments for `var`.
    fn zeros(var: &Var, fused: bool) -> candle_core::Result<Self> {
        let t = var.as_tensor();
        Ok(match fused && cpu::runs_here(t) {
            true => Self::Host(vec![0.0; t.elem_count()], vec![0.0; t.elem_count()]),
            false => Self::Tensors(t.zeros_like()?, t.zeros_like()?),
        })
    }

    /// Moments restored from saved tensors, as [`Moments::zeros`] would hold them.
    fn restored(var: &Var, first: Tensor, second: Tensor, fused: bool) -> candle_core::Result<Self> {
        let t = var.as_tensor();
        Ok(match fused && cpu::runs_here(t) {
            true => {
                let values = |m: &Tensor| m.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>();
                Self::Host(values(&first)?, values(&second)?)
            }
            false => Self::Tensors(first, second),
        })
    }

    /// Both moments as tensors of `var`'s shape.
    fn tensors(&self, var: &Var) -> candle_core::Result<(Tensor, Tensor)> {
        match self {
            Self::Host(m, v) => {
                let shape = var.as_tensor().shape();
                Ok((Tensor::from_slice(m, shape, &Device::Cpu)?, Tensor::from_slice(v, shape, &Device::Cpu)?))
            }
            Self::Tensors(m, v) => Ok((m.clone(), v.clone())),
        }
    }
}

/// Decoupled-weight-decay Adam over the named variables of a [`VarMap`].
pub struct AdamW {
    /// Variables by name, in name order (deterministic).
    vars: Vec<(String, Var)>,
    moments: Vec<Moments>,
    /// Whether CPU variables take the one-loop path ([`cpu`]); false only in tests, to
    /// compare it with the composed one.
    fused: bool,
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
        Self::with_vars(vars, weight_decay, true)
    }

    /// A fresh optimizer over `vars` (in name order), fused on the CPU or not.
    fn with_vars(vars: Vec<(String, Var)>, weight_decay: f64, fused: bool) -> candle_core::Result<Self> {
        let moments = vars.iter().map(|(_, v)| Moments::zeros(v, fused)).collect::<candle_core::Result<_>>()?;
        Ok(Self { vars, moments, fused, step: 0, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay, average: None })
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
        let norm = self.gradient_norm(&gs)?;
        let scale = if clip > 0.0 && norm > clip { clip / norm } else { 1.0 };
        self.step += 1;
        let t = self.step as i32;
        let (c1, c2) = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        let factors = cpu::Factors {
            scale: scale as f32,
            beta1: (self.beta1 as f32, (1.0 - self.beta1) as f32),
            beta2: (self.beta2 as f32, (1.0 - self.beta2) as f32),
            corrections: ((1.0 / c1) as f32, (1.0 / c2) as f32),
            eps: self.eps as f32,
            decay: (1.0 - lr * self.weight_decay) as f32,
            lr: lr as f32,
        };
        let (beta1, beta2, eps, weight_decay) = (self.beta1, self.beta2, self.eps, self.weight_decay);
        let update = |(((_, var), moments), g): ((&(String, Var), &mut Moments), Option<Tensor>)| {
            let Some(g) = g else { return Ok(()) };
            match moments {
                Moments::Host(m, v) => cpu::update(var.as_tensor(), &g, m, v, factors),
                Moments::Tensors(m, v) => {
                    let g = (g * scale)?;
                    *m = ((&*m * beta1)? + (&g * (1.0 - beta1))?)?;
                    *v = ((&*v * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
                    let m_hat = (&*m / c1)?;
                    let v_hat = (&*v / c2)?;
                    let update = (m_hat / (v_hat.sqrt()? + eps)?)?;
                    let decayed = (var.as_tensor() * (1.0 - lr * weight_decay))?;
                    var.set(&(decayed - (update * lr)?)?)
                }
            }
        };
        // The CPU loops on rayon's threads; a GPU's ops queued in order from this one.
        if self.moments.iter().all(|m| matches!(m, Moments::Host(..))) {
            self.vars.par_iter().zip(self.moments.par_iter_mut()).zip(gs.into_par_iter()).try_for_each(update)?;
        } else {
            self.vars.iter().zip(self.moments.iter_mut()).zip(gs).try_for_each(update)?;
        }
        if let Some((fraction, average)) = &mut self.average {
            // Detached, or each step's average would hold the last one through the
            // autograd graph (a chain of every step's tensors, never freed).
            let weights: Vec<Tensor> = self.vars.iter().map(|(_, v)| v.as_tensor().detach()).collect();
            let decay = Self::average_decay(*fraction, self.step);
            if average.is_empty() || decay == 0.0 {
                *average = weights.iter().map(|w| w.copy()).collect::<candle_core::Result<_>>()?;
            } else {
                let fused = self.fused && weights.iter().chain(average.iter()).all(cpu::runs_here);
                let blend = |(avg, w): (&mut Tensor, &Tensor)| -> candle_core::Result<()> {
                    *avg = match fused {
                        true => cpu::blend(avg, w, decay)?,
                        false => ((&*avg * decay)? + (w * (1.0 - decay))?)?,
                    };
                    Ok(())
                };
                match fused {
                    true => average.par_iter_mut().zip(weights.par_iter()).try_for_each(blend)?,
                    false => average.iter_mut().zip(weights.iter()).try_for_each(blend)?,
                }
            }
        }
        Ok(norm)
    }

    /// The global L2 norm of the gradients `gs`: each CPU gradient's squared sum in f64
    /// from its values; the others' on their device, read back in one transfer (one wait
    /// on a GPU instead of one per variable); summed in f64 in variable order.
    fn gradient_norm(&self, gs: &[Option<Tensor>]) -> candle_core::Result<f64> {
        let here = |g: &Tensor| self.fused && cpu::runs_here(g);
        let mut norm2 = 0.0;
        for g in gs.iter().flatten().filter(|g| here(g)) {
            norm2 += cpu::squared_sum(g)?;
        }
        let sums: Vec<Tensor> =
            gs.iter().flatten().filter(|g| !here(g)).map(|g| g.sqr()?.sum_all()).collect::<candle_core::Result<_>>()?;
        if !sums.is_empty() {
            norm2 += Tensor::stack(&sums, 0)?.to_vec1::<f32>()?.into_iter().map(f64::from).sum::<f64>();
        }
        Ok(norm2.sqrt())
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
    pub fn state(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut out = HashMap::new();
        for ((name, var), moments) in self.vars.iter().zip(&self.moments) {
            let (first, second) = moments.tensors(var)?;
            out.insert(format!("first.{name}"), first);
            out.insert(format!("second.{name}"), second);
        }
        Ok(out)
    }

    /// Restores the moments saved by [`AdamW::state`] and the step count.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, step: usize) -> Result<(), String> {
        let mut moments = Vec::with_capacity(self.vars.len());
        for (name, var) in &self.vars {
            let get = |key: String| -> Result<Tensor, String> {
                let t = state.get(&key).ok_or_else(|| format!("optimizer state has no {key}"))?;
                match t.shape() == var.as_tensor().shape() {
                    true => Ok(t.clone()),
                    false => Err(format!(
                        "optimizer state {key} is {:?}, its variable {:?}",
                        t.dims(),
                        var.as_tensor().dims()
                    )),
                }
            };
            let (first, second) = (get(format!("first.{name}"))?, get(format!("second.{name}"))?);
            moments.push(
                Moments::restored(var, first, second, self.fused)
                    .map_err(|e| format!("optimizer state of {name}: {e}"))?,
            );
        }
        self.moments = moments;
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

    /// Three variables of other shapes with seeded values, in name order.
    fn seeded_vars(seed: u64) -> Vec<(String, Var)> {
        let mut x = seed;
        let mut next = move || {
            // xorshift64, values in [-1, 1).
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f32 / (1u64 << 53) as f32 * 2.0 - 1.0
        };
        [("a", vec![3, 4]), ("b", vec![5]), ("c", vec![2, 3, 2])]
            .into_iter()
            .map(|(name, shape): (&str, Vec<usize>)| {
                let n = shape.iter().product();
                let values: Vec<f32> = (0..n).map(|_| next()).collect();
                (name.to_string(), Var::from_tensor(&Tensor::from_vec(values, shape, &Device::Cpu).unwrap()).unwrap())
            })
            .collect()
    }

    /// Runs `steps` AdamW steps (fused or composed) on a quartic loss of the seeded
    /// variables, whose gradients change sign and size from step to step; the third
    /// variable gets no gradient in odd steps. Returns each step's norm, the weights and
    /// the average after the last.
    fn run(fused: bool, clip: f64, steps: usize) -> (Vec<f64>, Vec<Vec<f32>>, Vec<Vec<f32>>) {
        let vars = seeded_vars(7);
        let mut opt = AdamW::with_vars(vars.clone(), 0.05, fused).unwrap().with_average(0.5);
        let mut norms = Vec::new();
        for step in 0..steps {
            let mut loss = Tensor::new(0f32, &Device::Cpu).unwrap();
            for (i, (_, v)) in vars.iter().enumerate() {
                if i == 2 && step % 2 == 1 {
                    continue;
                }
                let shifted = (v.as_tensor() - 0.3 * (step as f64 + 1.0) / (i as f64 + 1.0)).unwrap();
                let term = (shifted.sqr().unwrap().sqr().unwrap().sum_all().unwrap() * (1.0 + i as f64)).unwrap();
                loss = (loss + term).unwrap();
            }
            norms.push(opt.step(&loss.backward().unwrap(), 0.05, clip).unwrap());
        }
        let values = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let weights = vars.iter().map(|(_, v)| values(v.as_tensor())).collect();
        let average = opt.average().unwrap();
        let average = vars.iter().map(|(name, _)| values(&average[name])).collect();
        (norms, weights, average)
    }

    /// The one-loop CPU path against the composed one (candle's operations, the path a
    /// GPU takes): without clipping the same bits after eight steps, weights and average
    /// (both multiply by the same f32 factors in the same order); with clipping active the
    /// norms differ in rounding (f64 sums of the values against f32 sums on the device),
    /// so the weights agree to float32 rounding.
    #[test]
    fn the_fused_update_equals_the_composed_one() {
        let (norms, weights, average) = run(true, 0.0, 8);
        let (norms_c, weights_c, average_c) = run(false, 0.0, 8);
        assert_eq!(weights, weights_c, "weights");
        assert_eq!(average, average_c, "average");
        for (a, b) in norms.iter().zip(&norms_c) {
            assert!((a - b).abs() <= 1e-6 * b, "norm {a} against {b}");
        }
        let (norms, weights, _) = run(true, 0.5, 8);
        let (norms_c, weights_c, _) = run(false, 0.5, 8);
        assert!(norms.iter().all(|&n| n > 0.5), "{norms:?}");
        for (a, b) in norms.iter().zip(&norms_c) {
            assert!((a - b).abs() <= 1e-6 * b, "norm {a} against {b}");
        }
        for (w, c) in weights.iter().flatten().zip(weights_c.iter().flatten()) {
            assert!((w - c).abs() <= 1e-5 * c.abs().max(1.0), "{w} against {c}");
        }
    }

    /// The moments saved and restored in the middle of a run: the next steps as if it
    /// had not stopped (the same bits), and a moment of the wrong shape refused by name.
    #[test]
    fn restored_moments_continue_the_run_exactly() {
        let vars = seeded_vars(11);
        let loss = |vars: &[(String, Var)]| {
            let mut loss = Tensor::new(0f32, &Device::Cpu).unwrap();
            for (_, v) in vars {
                loss = (loss + (v.as_tensor() - 0.7).unwrap().sqr().unwrap().sum_all().unwrap()).unwrap();
            }
            loss.backward().unwrap()
        };
        let mut opt = AdamW::with_vars(vars.clone(), 0.01, true).unwrap();
        for _ in 0..3 {
            opt.step(&loss(&vars), 0.1, 1.0).unwrap();
        }
        let state = opt.state().unwrap();
        let copies: Vec<(String, Var)> =
            vars.iter().map(|(n, v)| (n.clone(), Var::from_tensor(&v.as_tensor().copy().unwrap()).unwrap())).collect();
        let mut resumed = AdamW::with_vars(copies.clone(), 0.01, true).unwrap();
        resumed.load_state(&state, 3).unwrap();
        for _ in 0..3 {
            opt.step(&loss(&vars), 0.1, 1.0).unwrap();
            resumed.step(&loss(&copies), 0.1, 1.0).unwrap();
        }
        for ((_, a), (_, b)) in vars.iter().zip(&copies) {
            let values = |v: &Var| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            assert_eq!(values(a), values(b));
        }
        let mut wrong = state.clone();
        wrong.insert("second.b".into(), Tensor::zeros(4, DType::F32, &Device::Cpu).unwrap());
        let err = resumed.load_state(&wrong, 3).expect_err("a moment of the wrong shape");
        assert!(err.contains("second.b") && err.contains("[4]") && err.contains("[5]"), "{err}");
    }
}
