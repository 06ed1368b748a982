//! A supersampled drawing surface: plotters draws at `SUPERSAMPLE` times the size, and
//! the picture is box-filtered down when saved, which anti-aliases every line.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::Context;
use plotters::prelude::*;

/// Linear supersampling factor.
pub const SUPERSAMPLE: u32 = 3;

/// Font family name registered with plotters when a font file is found.
pub const FONT: &str = "sans-serif";

/// Registers a TrueType font with plotters once; returns whether text can be drawn.
///
/// `NASHFORMER_FONT` names a `.ttf` file; otherwise common system locations are tried.
pub fn fonts_available() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        let candidates = std::env::var_os("NASHFORMER_FONT").map(std::path::PathBuf::from).into_iter().chain(
            [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
                "/Library/Fonts/Arial.ttf",
                "/System/Library/Fonts/Supplemental/Arial.ttf",
                "C:\\Windows\\Fonts\\arial.ttf",
            ]
            .into_iter()
            .map(std::path::PathBuf::from),
        );
        for path in candidates {
            let Ok(bytes) = std::fs::read(&path) else { continue };
            // plotters keeps fonts for the whole process; the leak is one file, once.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
        false
    })
}

/// An RGB picture being drawn at supersampled resolution.
pub struct Canvas {
    /// Final width in pixels.
    pub width: u32,
    /// Final height in pixels.
    pub height: u32,
    buffer: Vec<u8>,
}

impl Canvas {
    /// A white canvas of the final size `width x height`.
    pub fn new(width: u32, height: u32) -> Self {
        let n = (width * SUPERSAMPLE) as usize * (height * SUPERSAMPLE) as usize * 3;
        Self { width, height, buffer: vec![255; n] }
    }

    /// Draws with plotters on the supersampled surface (coordinates in supersampled pixels).
    pub fn draw(
        &mut self,
        paint: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let size = (self.width * SUPERSAMPLE, self.height * SUPERSAMPLE);
        let root = BitMapBackend::with_buffer(&mut self.buffer, size).into_drawing_area();
        paint(&root)?;
        root.present().map_err(|e| anyhow::anyhow!("drawing: {e}"))?;
        Ok(())
    }

    /// Copies `other` onto this canvas with its top-left corner at final pixel `(x, y)`,
    /// clipped to this canvas.
    pub fn paste(&mut self, other: &Canvas, x: u32, y: u32) {
        let s = SUPERSAMPLE as usize;
        let (dst_w, dst_h) = (self.width as usize * s, self.height as usize * s);
        let src_w = other.width as usize * s;
        let (x0, y0) = (x as usize * s, y as usize * s);
        for row in 0..other.height as usize * s {
            let ty = y0 + row;
            if ty >= dst_h || x0 >= dst_w {
                break;
            }
            let n = src_w.min(dst_w - x0);
            let src = &other.buffer[row * src_w * 3..(row * src_w + n) * 3];
            self.buffer[(ty * dst_w + x0) * 3..(ty * dst_w + x0 + n) * 3].copy_from_slice(src);
        }
    }

    /// Box-filters down to the final size and writes a PNG atomically.
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let (w, h, s) = (self.width as usize, self.height as usize, SUPERSAMPLE as usize);
        let big_w = w * s;
        let mut small = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for dy in 0..s {
                    let row = (y * s + dy) * big_w;
                    for dx in 0..s {
                        let i = (row + x * s + dx) * 3;
                        for (acc, &v) in sum.iter_mut().zip(&self.buffer[i..i + 3]) {
                            *acc += u32::from(v);
                        }
                    }
                }
                let n = (s * s) as u32;
                for (out, acc) in small[(y * w + x) * 3..][..3].iter_mut().zip(sum) {
                    *out = ((acc + n / 2) / n) as u8;
                }
            }
        }
        write_rgb(path, self.width, self.height, &small)
    }
}

/// Writes 8-bit RGB pixels as a PNG, atomically.
fn write_rgb(path: &Path, width: u32, height: u32, pixels: &[u8]) -> anyhow::Result<()> {
    nashformer_scene::write_atomically(path, |file| {
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer.write_image_data(pixels).map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)?;
        Ok(())
    })
    .with_context(|| format!("writing {}", path.display()))
}

/// Reads an 8-bit RGB PNG written by [`Canvas::save_png`]: (width, height, pixels).
fn read_rgb(path: &Path) -> anyhow::Result<(u32, u32, Vec<u8>)> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .with_context(|| format!("{}: not a PNG", path.display()))?;
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut pixels).with_context(|| format!("decoding {}", path.display()))?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        anyhow::bail!("{}: expected an 8-bit RGB PNG", path.display());
    }
    pixels.truncate(info.buffer_size());
    Ok((info.width, info.height, pixels))
}

/// Places PNG pictures left to right (tops aligned, `gap` white pixels apart) in one PNG.
pub fn side_by_side(parts: &[&Path], gap: u32, out: &Path) -> anyhow::Result<()> {
    let pictures = parts.iter().map(|p| read_rgb(p)).collect::<anyhow::Result<Vec<_>>>()?;
    let width = pictures.iter().map(|p| p.0).sum::<u32>() + gap * (pictures.len().max(1) as u32 - 1);
    let height = pictures.iter().map(|p| p.1).max().unwrap_or(1);
    let mut pixels = vec![255u8; (width * height * 3) as usize];
    let mut x0 = 0u32;
    for (w, h, src) in &pictures {
        for y in 0..*h {
            let from = (y * w * 3) as usize;
            let to = ((y * width + x0) * 3) as usize;
            pixels[to..to + (*w * 3) as usize].copy_from_slice(&src[from..from + (*w * 3) as usize]);
        }
        x0 += w + gap;
    }
    write_rgb(out, width, height, &pixels)
}
