//! The weights' seeded initialisation, the same for every model trained here.

use anyhow::bail;
use candle_core::Tensor;
use candle_nn::VarMap;
use nashformer_model::rng::XorShift64Star;

/// Sets every variable from `seed`, as candle's defaults would but reproducibly: linear
/// weights and biases uniform in +-1/sqrt(fan_in), layer-norm scales 1 and shifts 0.
pub fn deterministic_init(map: &VarMap, seed: u64) -> anyhow::Result<()> {
    let data = map.data().lock().expect("var map lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let mut rng = XorShift64Star(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let prefix = name.rsplit_once('.').map_or("", |(p, _)| p);
        let sibling = data.get(&format!("{prefix}.weight")).map(|w| w.dims().to_vec());
        let values: Vec<f32> = match (name.ends_with(".weight"), dims.len(), sibling.as_deref()) {
            (true, 2, _) => {
                let bound = 1.0 / (dims[1] as f32).sqrt();
                (0..dims[0] * dims[1]).map(|_| (2.0 * rng.uniform_f32() - 1.0) * bound).collect()
            }
            (true, 1, _) => vec![1.0; dims[0]],
            (false, 1, Some([_, fan_in])) => {
                let bound = 1.0 / (*fan_in as f32).sqrt();
                (0..dims[0]).map(|_| (2.0 * rng.uniform_f32() - 1.0) * bound).collect()
            }
            (false, 1, _) => vec![0.0; dims[0]],
            _ => bail!("cannot initialise variable {name} of shape {dims:?}"),
        };
        var.set(&Tensor::from_vec(values, dims.as_slice(), var.device())?)?;
    }
    Ok(())
}
