//! Where the tensors live: `--device cpu | cuda | cuda:N`.

use anyhow::{bail, Context};
use candle_core::Device;

/// `cpu`, `cuda` or `cuda:N` (CUDA needs a build with `--features cuda`).
pub fn parse_device(spec: &str) -> anyhow::Result<Device> {
    match spec {
        "cpu" => Ok(Device::Cpu),
        _ => {
            let ordinal = match spec.strip_prefix("cuda") {
                Some("") => 0,
                Some(rest) => rest
                    .strip_prefix(':')
                    .and_then(|n| n.parse().ok())
                    .with_context(|| format!("--device {spec}: use cpu, cuda or cuda:N"))?,
                None => bail!("--device {spec}: use cpu, cuda or cuda:N"),
            };
            if !cfg!(feature = "cuda") {
                bail!("--device {spec}: this build has no CUDA; rebuild with `cargo build --release --features cuda`");
            }
            Device::new_cuda(ordinal).with_context(|| format!("--device {spec}: CUDA device {ordinal} could not start"))
        }
    }
}
