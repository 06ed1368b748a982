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
}

/// The loss of `logits` (`[B, K]` row-major) and its gradient, by autograd.
fn loss_and_gradient(
    logits: &[f64],
    k: usize,
    labels: &[Vec<usize>],
    targets: &[Vec<f32>],
    variant: PredictedHistogram,
) -> (f64, Vec<f64>) {
    let t = Tensor::from_slice(logits, (logits.len() / k, k), &Device::Cpu).unwrap();
    let var = Var::from_tensor(&t).unwrap();
    let loss = coverage_loss(var.as_tensor(), labels, targets, variant).unwrap();
    let grad = loss.backward().unwrap().get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    (loss.to_scalar::<f64>().unwrap(), grad)
}

/// Eq. 16's variant, `q = softmax over labels of the summed logits`: its value by hand,
/// zero where that softmax equals `q*`, and its gradient against central differences.
#[test]
fn the_eq_16_variant_value_zero_and_gradient() {
    let variant = PredictedHistogram::SummedLogits;
    let logits = [0.5f64, -0.3, 1.2, 0.0, 0.7, -1.0, 0.2, 0.4];
    let labels = vec![vec![0, 1, 1, 2], vec![1, 0, 0, 1]];
    let targets = vec![vec![0.5f32, 0.3, 0.2], vec![0.25f32, 0.75]];
    let (got, analytic) = loss_and_gradient(&logits, 4, &labels, &targets, variant);
    let mut want = 0.0;
    for s in 0..2 {
        let m = targets[s].len();
        let mut summed = vec![0.0; m];
        for (c, &l) in labels[s].iter().enumerate() {
            summed[l] += logits[s * 4 + c];
        }
        let q = softmax(&summed);
        want += (0..m).map(|j| q[j] * (q[j].ln() - f64::from(targets[s][j]).ln())).sum::<f64>();
    }
    want /= 2.0;
    assert!(want > 0.01 && (got - want).abs() < 1e-6, "{got} vs {want}");
    let h = 1e-6;
    for i in 0..logits.len() {
        let at = |d: f64| {
            let mut x = logits.to_vec();
            x[i] += d;
            loss_and_gradient(&x, 4, &labels, &targets, variant).0
        };
        let numeric = (at(h) - at(-h)) / (2.0 * h);
        assert!((numeric - analytic[i]).abs() < 1e-6, "logit {i}: numeric {numeric}, autograd {}", analytic[i]);
    }
    // Logits whose sums per label are ln q* (label 1 of scene 0 split over two
    // candidates): the loss is 0, and so is its gradient (to the 1e-8 by which the f32
    // targets miss summing to 1).
    let (t0, t1) = (&targets[0], &targets[1]);
    let ln = |v: f32| f64::from(v).ln();
    let split = ln(t0[1]) / 2.0;
    let matched = [ln(t0[0]), split, split, ln(t0[2]), ln(t1[1]) - 1.0, ln(t1[0]) / 2.0, ln(t1[0]) / 2.0, 1.0];
    let (zero, grad) = loss_and_gradient(&matched, 4, &labels, &targets, variant);
    assert!(zero.abs() < 1e-7 && grad.iter().all(|g| g.abs() < 1e-7), "{zero} {grad:?}");
}
