//! Joint intention points: k-means over the training set's joint endpoint pairs.

use nashformer_scene::token::FUTURE_CHANNELS;
use nashformer_scene::SceneTokens;

/// A scene's joint endpoint: each target's last observed future position in its own
/// frame, `[x0, y0, x1, y1]`; `None` when a target has no observed future.
pub fn endpoint_pair(tokens: &SceneTokens) -> Option<[f32; 4]> {
    let mut out = [0f32; 4];
    for (i, view) in tokens.views.iter().enumerate() {
        let f = view.future_valid.len() / 2;
        let last = (0..f).rev().find(|&t| view.future_valid[t])?;
        out[2 * i] = view.future[last * FUTURE_CHANNELS];
        out[2 * i + 1] = view.future[last * FUTURE_CHANNELS + 1];
    }
    Some(out)
}

/// `k` centres of `points` by k-means (k-means++ seeding, then Lloyd's iterations until
/// no assignment changes or 100 rounds), deterministic for `seed`. With fewer distinct
/// points than `k`, centres repeat.
pub fn intention_points(points: &[[f32; 4]], k: usize, seed: u64) -> Vec<[f32; 4]> {
    if points.is_empty() || k == 0 {
        return vec![[0.0; 4]; k];
    }
    let mut rng = crate::rng::XorShift64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut uniform = move || rng.uniform_f64();
    let d2 = |a: &[f32; 4], b: &[f32; 4]| a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>();
    let mut centres = vec![points[(uniform() * points.len() as f64) as usize % points.len()]];
    let mut nearest: Vec<f64> = points.iter().map(|p| d2(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        let next = if total <= 0.0 {
            centres[centres.len() % centres.len().max(1)]
        } else {
            let mut x = uniform() * total;
            let mut chosen = points.len() - 1;
            for (i, &w) in nearest.iter().enumerate() {
                if x < w {
                    chosen = i;
                    break;
                }
                x -= w;
            }
            points[chosen]
        };
        for (n, p) in nearest.iter_mut().zip(points) {
            *n = n.min(d2(p, &next));
        }
        centres.push(next);
    }
    let mut assignment = vec![usize::MAX; points.len()];
    for _ in 0..100 {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let best = (0..k).min_by(|&a, &b| d2(p, &centres[a]).total_cmp(&d2(p, &centres[b]))).expect("k > 0");
            if assignment[i] != best {
                assignment[i] = best;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&[f32; 4]> =
                points.iter().zip(&assignment).filter(|(_, &a)| a == c).map(|(p, _)| p).collect();
            if members.is_empty() {
                continue;
            }
            for j in 0..4 {
                centre[j] = members.iter().map(|m| f64::from(m[j])).sum::<f64>() as f32 / members.len() as f32;
            }
        }
    }
    centres
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_means_finds_separated_clusters() {
        // Three tight clusters around (0,0,0,0), (10,0,10,0), (0,20,0,20).
        let mut points = Vec::new();
        for i in 0..30 {
            let e = (i % 5) as f32 * 0.1;
            points.push([e, 0.0, e, 0.0]);
            points.push([10.0 + e, 0.0, 10.0, e]);
            points.push([0.0, 20.0 + e, 0.0, 20.0]);
        }
        let mut centres = intention_points(&points, 3, 7);
        centres.sort_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])));
        assert!((centres[0][0] - 0.2).abs() < 1e-4 && centres[0][1].abs() < 1e-6);
        assert!((centres[1][0] - 10.2).abs() < 1e-4);
        assert!((centres[2][1] - 20.2).abs() < 1e-4);
        assert_eq!(intention_points(&points, 3, 7), intention_points(&points, 3, 7), "deterministic for a seed");
    }
}
