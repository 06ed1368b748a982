//! Each loss against values computed independently (plain f64 arithmetic of the formula,
//! written out in the test), and a central finite-difference check of its gradient.

use candle_core::{Device, Tensor, Var};
use nashformer_losses::*;

const F: usize = 3;

/// One scene: trajectories `[1, 2, K=2, F, 7]` and ground truth `[1, 2, F, 4]`.
fn example() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut traj = vec![0f64; 2 * 2 * F * 7];
    for (i, v) in traj.iter_mut().enumerate() {
        *v = ((i * 37 % 23) as f64 - 11.0) / 10.0; // values in [-1.1, 1.1]
    }
    let future: Vec<f64> = (0..2 * F * 4).map(|i| ((i * 13 % 17) as f64 - 8.0) / 7.0).collect();
    let valid = vec![1.0, 1.0, 0.0, 1.0, 1.0, 1.0]; // agent 0's last step unobserved
    (traj, future, valid)
}

fn tensors(traj: &[f64], future: &[f64], valid: &[f64]) -> (Tensor, Tensor, Tensor) {
    let d = Device::Cpu;
    (
        Tensor::from_slice(traj, (1, 2, 2, F, 7), &d).unwrap(),
        Tensor::from_slice(future, (1, 2, F, 4), &d).unwrap(),
        Tensor::from_slice(valid, (1, 2, F), &d).unwrap(),
    )
}

/// The bivariate Gaussian NLL written out (clamps as documented).
fn nll_by_hand(p: &[f64], g: &[f64]) -> f64 {
    let lsx = p[2].clamp(LOG_SIGMA_RANGE.0, LOG_SIGMA_RANGE.1);
    let lsy = p[3].clamp(LOG_SIGMA_RANGE.0, LOG_SIGMA_RANGE.1);
    let rho = p[4].clamp(-RHO_LIMIT, RHO_LIMIT);
    let zx = (g[0] - p[0]) / lsx.exp();
    let zy = (g[1] - p[1]) / lsy.exp();
    let q = zx * zx + zy * zy - 2.0 * rho * zx * zy;
    (2.0 * std::f64::consts::PI).ln() + lsx + lsy + 0.5 * (1.0 - rho * rho).ln() + q / (2.0 * (1.0 - rho * rho))
}

#[test]
fn gmm_nll_and_velocity_match_the_formulas() {
    let (traj, future, valid) = example();
    let (t, fu, va) = tensors(&traj, &future, &valid);
    let mode = 1usize;
    let chosen = gather_positive(&t, &[mode as u32]).unwrap();
    let got = gmm_nll(&chosen, &fu, &va).unwrap().to_scalar::<f64>().unwrap();
    let got_vel = velocity_loss(&chosen, &fu, &va).unwrap().to_scalar::<f64>().unwrap();
    let (mut sum, mut vel, mut n) = (0.0, 0.0, 0.0);
    for a in 0..2 {
        for s in 0..F {
            if valid[a * F + s] == 0.0 {
                continue;
            }
            let p = &traj[((a * 2 + mode) * F + s) * 7..][..7];
            let g = &future[(a * F + s) * 4..][..4];
            sum += nll_by_hand(p, g);
            vel += (p[5] - g[2]).abs() + (p[6] - g[3]).abs();
            n += 1.0;
        }
    }
    assert!((got - sum / n).abs() < 1e-12, "{got} vs {}", sum / n);
    assert!((got_vel - vel / n).abs() < 1e-12);
}

#[test]
fn dense_loss_matches_the_formula() {
    let p: Vec<f64> = (0..2 * F * 4).map(|i| i as f64 * 0.1).collect();
    let g: Vec<f64> = (0..2 * F * 4).map(|i| 1.0 - i as f64 * 0.05).collect();
    let valid = [1.0, 0.0, 1.0, 1.0, 1.0, 0.0];
    let t = |v: &[f64]| Tensor::from_slice(v, (1, 2, 1, F, 4), &Device::Cpu).unwrap();
    let got = dense_future_loss(&t(&p), &t(&g), &Tensor::from_slice(&valid, (1, 2, 1, F), &Device::Cpu).unwrap())
        .unwrap()
        .to_scalar::<f64>()
        .unwrap();
    let (mut sum, mut n) = (0.0, 0.0);
    for step in 0..2 * F {
        if valid[step] == 1.0 {
            sum += (0..4).map(|c| (p[step * 4 + c] - g[step * 4 + c]).abs()).sum::<f64>();
            n += 1.0;
        }
    }
    assert!((got - sum / n).abs() < 1e-12, "{got} vs {}", sum / n);
}

#[test]
fn classification_matches_the_formula() {
    let logits = [0.3f64, -1.2, 2.0, 0.0];
    let t = Tensor::from_slice(&logits, (2, 2), &Device::Cpu).unwrap();
    let got = classification_loss(&t, &[1, 0]).unwrap().to_scalar::<f64>().unwrap();
    let lse = |a: f64, b: f64| (a.exp() + b.exp()).ln();
    let want = ((lse(0.3, -1.2) + 1.2) + (lse(2.0, 0.0) - 2.0)) / 2.0;
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
}

#[test]
fn positive_mode_is_the_nearest_prediction() {
    let (mut traj, future, valid) = example();
    // Put mode 0's endpoints right on the ground truth (agent 0's last valid step is 1).
    for (a, last) in [(0usize, 1usize), (1, 2)] {
        let i = ((a * 2) * F + last) * 7;
        traj[i] = future[(a * F + last) * 4];
        traj[i + 1] = future[(a * F + last) * 4 + 1];
    }
    let (t, fu, va) = tensors(&traj, &future, &valid);
    let no_anchors = Tensor::zeros((1, 2, 2, 2), candle_core::DType::F64, &Device::Cpu).unwrap();
    assert_eq!(positive_modes(&t, &fu, &va, &no_anchors, PositiveMode::NearestPrediction).unwrap(), vec![0]);
    // Agent 0's last observed step is 1 (future values 4, 5), agent 1's is 2 (20, 21).
    // Anchors `[1, 2, K, 2]`: mode 0 far off for both agents, mode 1 on the ground truth.
    let anchors = [100.0, 0.0, future[4], future[5], 100.0, 0.0, future[20], future[21]];
    let anchors = Tensor::from_slice(&anchors, (1, 2, 2, 2), &Device::Cpu).unwrap();
    assert_eq!(positive_modes(&t, &fu, &va, &anchors, PositiveMode::NearestIntention).unwrap(), vec![1]);
    // Only one agent's anchor near: the mean over both agents decides (mode 0 wins when
    // its far agent is nearer than mode 1's).
    let mixed =
        [future[4], future[5], future[4] + 9.0, future[5], future[20] + 3.0, future[21], future[20], future[21]];
    let mixed = Tensor::from_slice(&mixed, (1, 2, 2, 2), &Device::Cpu).unwrap();
    assert_eq!(positive_modes(&t, &fu, &va, &mixed, PositiveMode::NearestIntention).unwrap(), vec![0]);
}

/// Central differences of `loss` with respect to every input value against autograd.
fn check_gradient(loss: &dyn Fn(&Tensor) -> Tensor, x: &[f64], shape: &[usize]) {
    let var = Var::from_tensor(&Tensor::from_slice(x, shape, &Device::Cpu).unwrap()).unwrap();
    let grads = loss(var.as_tensor()).backward().unwrap();
    let analytic = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let h = 1e-6;
    for i in 0..x.len() {
        let eval = |delta: f64| {
            let mut y = x.to_vec();
            y[i] += delta;
            loss(&Tensor::from_slice(&y, shape, &Device::Cpu).unwrap()).to_scalar::<f64>().unwrap()
        };
        let numeric = (eval(h) - eval(-h)) / (2.0 * h);
        assert!(
            (numeric - analytic[i]).abs() < 1e-5 * (1.0 + numeric.abs()),
            "d/dx[{i}]: numeric {numeric}, autograd {}",
            analytic[i]
        );
    }
}

#[test]
fn gradients_match_finite_differences() {
    let (traj, future, valid) = example();
    let (_, fu, va) = tensors(&traj, &future, &valid);
    let shape = [1, 2, 2, F, 7];
    check_gradient(&|t| gmm_nll(&gather_positive(t, &[1]).unwrap(), &fu, &va).unwrap(), &traj, &shape);
    check_gradient(&|t| velocity_loss(&gather_positive(t, &[0]).unwrap(), &fu, &va).unwrap(), &traj, &shape);
    // Dense loss: 1 scene, 2 views, 1 agent, F steps.
    let dense: Vec<f64> = (0..2 * F * 4).map(|i| (i as f64 * 0.37).sin()).collect();
    let dense_gt = Tensor::from_vec(
        (0..2 * F * 4).map(|i| (i as f64 * 0.11).cos()).collect::<Vec<_>>(),
        (1, 2, 1, F, 4),
        &Device::Cpu,
    )
    .unwrap();
    let dense_valid = Tensor::from_slice(&valid, (1, 2, 1, F), &Device::Cpu).unwrap();
    check_gradient(&|t| dense_future_loss(t, &dense_gt, &dense_valid).unwrap(), &dense, &[1, 2, 1, F, 4]);
    let logits = [0.3f64, -1.2, 2.0, 0.0, 0.7, -0.4];
    check_gradient(&|t| classification_loss(t, &[2, 0]).unwrap(), &logits, &[2, 3]);
}
