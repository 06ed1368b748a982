//! The coverage loss against the KL written out, and its gradient by finite differences.

use candle_core::{Device, Tensor, Var};
use nashformer_game::{coverage_loss, PredictedHistogram};

fn softmax(x: &[f64]) -> Vec<f64> {
    let m = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = x.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

#[test]
fn value_and_gradient() {
    let logits = [0.5f64, -0.3, 1.2, 0.0, 0.7, -1.0, 0.2, 0.4];
    let labels = vec![vec![0, 1, 1, 2], vec![1, 0, 0, 1]];
    let targets = vec![vec![0.5f32, 0.3, 0.2], vec![0.25f32, 0.75]];
    let t = Tensor::from_slice(&logits, (2, 4), &Device::Cpu).unwrap();
    let got = coverage_loss(&t, &labels, &targets, PredictedHistogram::SummedProbabilities)
        .unwrap()
        .to_scalar::<f64>()
        .unwrap();
    // KL(q || q*) with q the softmax summed per label, by hand, averaged over the 2 scenes.
    let mut want = 0.0;
    for s in 0..2 {
        let p = softmax(&logits[s * 4..s * 4 + 4]);
        let m = targets[s].len();
        let mut q = vec![0.0; m];
        for (c, &l) in labels[s].iter().enumerate() {
            q[l] += p[c];
        }
        want += (0..m).map(|j| q[j] * (q[j].ln() - f64::from(targets[s][j]).ln())).sum::<f64>();
    }
    want /= 2.0;
    assert!((got - want).abs() < 1e-6, "{got} vs {want}");

    // Gradient with respect to the logits: autograd against central differences.
    let var = Var::from_tensor(&t).unwrap();
    let grads = coverage_loss(var.as_tensor(), &labels, &targets, PredictedHistogram::SummedProbabilities)
        .unwrap()
        .backward()
        .unwrap();
    let analytic = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let h = 1e-6;
    for i in 0..logits.len() {
        let eval = |d: f64| {
            let mut x = logits.to_vec();
            x[i] += d;
            coverage_loss(
                &Tensor::from_slice(&x, (2, 4), &Device::Cpu).unwrap(),
                &labels,
                &targets,
                PredictedHistogram::SummedProbabilities,
            )
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
        };
        let numeric = (eval(h) - eval(-h)) / (2.0 * h);
        assert!((numeric - analytic[i]).abs() < 1e-6, "logit {i}: numeric {numeric}, autograd {}", analytic[i]);
    }
    // The eq. 16 variant is a proper KL too (non-negative, zero when q = q*).
    let v = coverage_loss(&t, &labels, &targets, PredictedHistogram::SummedLogits).unwrap().to_scalar::<f64>().unwrap();
    assert!(v >= 0.0);
}
