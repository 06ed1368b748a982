//! A gzip-compressed tar archive of regular files (POSIX ustar), written and read back.

use std::io::{Read, Write};

use anyhow::{bail, Context};

/// Tar block size.
const BLOCK: usize = 512;

/// Writes `files` (name, bytes) as a `.tar.gz` into `out`. Names are at most 100 bytes of
/// ASCII; sizes under 8 GiB (ustar's limits).
pub fn write_tar_gz<W: Write>(out: W, files: &[(String, Vec<u8>)], mtime: u64) -> anyhow::Result<W> {
    let mut gz = flate2::write::GzEncoder::new(out, flate2::Compression::default());
    for (name, bytes) in files {
        gz.write_all(&header(name, bytes.len() as u64, mtime)?)?;
        gz.write_all(bytes)?;
        let pad = (BLOCK - bytes.len() % BLOCK) % BLOCK;
        gz.write_all(&vec![0u8; pad])?;
    }
    // The end of the archive: two zero blocks.
    gz.write_all(&[0u8; 2 * BLOCK])?;
    Ok(gz.finish()?)
}

/// A ustar header block for a regular file.
fn header(name: &str, size: u64, mtime: u64) -> anyhow::Result<[u8; BLOCK]> {
    if name.is_empty() || name.len() > 100 || !name.is_ascii() {
        bail!("{name:?}: a tar member's name must be 1 to 100 ASCII bytes");
    }
    if size >= 1 << 33 {
        bail!("{name}: {size} bytes is too large for a ustar member");
    }
    let mut h = [0u8; BLOCK];
    let octal = |h: &mut [u8; BLOCK], at: usize, width: usize, value: u64| {
        let digits = format!("{value:0w$o}", w = width - 1);
        h[at..at + width - 1].copy_from_slice(digits.as_bytes());
    };
    h[..name.len()].copy_from_slice(name.as_bytes());
    octal(&mut h, 100, 8, 0o644);
    octal(&mut h, 108, 8, 0);
    octal(&mut h, 116, 8, 0);
    octal(&mut h, 124, 12, size);
    octal(&mut h, 136, 12, mtime);
    h[156] = b'0';
    h[257..263].copy_from_slice(b"ustar\0");
    h[263..265].copy_from_slice(b"00");
    // The checksum is computed with its own field as spaces, then written as six octal
    // digits, a NUL and a space.
    h[148..156].copy_from_slice(b"        ");
    let sum: u64 = h.iter().map(|&b| u64::from(b)).sum();
    let digits = format!("{sum:06o}\0 ");
    h[148..156].copy_from_slice(digits.as_bytes());
    Ok(h)
}

/// Reads back the regular files of a `.tar.gz` (name, bytes), checking each header's checksum.
pub fn read_tar_gz<R: Read>(input: R) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(input).read_to_end(&mut bytes).context("not a gzip stream")?;
    let mut files = Vec::new();
    let mut at = 0;
    while at + BLOCK <= bytes.len() {
        let h = &bytes[at..at + BLOCK];
        if h.iter().all(|&b| b == 0) {
            return Ok(files);
        }
        let field = |from: usize, to: usize| {
            let raw = &h[from..to];
            let end = raw.iter().position(|&b| b == 0).unwrap_or(raw.len());
            String::from_utf8_lossy(&raw[..end]).trim().to_string()
        };
        let number = |from: usize, to: usize| -> anyhow::Result<u64> {
            let text = field(from, to);
            u64::from_str_radix(&text, 8).with_context(|| format!("tar header at byte {at}: {text:?} is not octal"))
        };
        let stored = number(148, 156)?;
        let sum: u64 =
            h.iter().enumerate().map(|(i, &b)| if (148..156).contains(&i) { 32 } else { u64::from(b) }).sum();
        if sum != stored {
            bail!("tar header at byte {at}: checksum {stored} but the header sums to {sum}");
        }
        let size = usize::try_from(number(124, 136)?)?;
        let start = at + BLOCK;
        let end = start.checked_add(size).filter(|&e| e <= bytes.len());
        let Some(end) = end else { bail!("tar member at byte {at}: {size} bytes run past the archive") };
        if h[156] == b'0' || h[156] == 0 {
            files.push((field(0, 100), bytes[start..end].to_vec()));
        }
        at = start + size.div_ceil(BLOCK) * BLOCK;
    }
    bail!("the tar archive ends without its two zero blocks")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_come_back_as_written() {
        let files = vec![
            ("a.binproto".to_string(), vec![1u8, 2, 3]),
            ("empty".to_string(), Vec::new()),
            ("block.bin".to_string(), vec![7u8; 1024]),
        ];
        let bytes = write_tar_gz(Vec::new(), &files, 1_700_000_000).unwrap();
        assert_eq!(read_tar_gz(bytes.as_slice()).unwrap(), files);
    }

    #[test]
    fn the_header_is_posix_ustar() {
        // Field offsets and the checksum rule from POSIX.1-1988 (ustar): name at 0, size at
        // 124 (11 octal digits), checksum at 148 = sum of the header's bytes with the
        // checksum field counted as 8 spaces.
        let h = header("x", 1000, 0).unwrap();
        assert_eq!(&h[124..136], b"00000001750\0");
        assert_eq!(&h[257..265], b"ustar\x0000");
        let sum: u64 =
            h.iter().enumerate().map(|(i, &b)| if (148..156).contains(&i) { 32 } else { u64::from(b) }).sum();
        assert_eq!(u64::from_str_radix(std::str::from_utf8(&h[148..154]).unwrap(), 8).unwrap(), sum);
        assert!(header(&"n".repeat(101), 1, 0).is_err());
    }

    #[test]
    fn a_damaged_header_is_refused() {
        let bytes = write_tar_gz(Vec::new(), &[("a".to_string(), vec![1u8; 10])], 0).unwrap();
        let mut plain = Vec::new();
        flate2::read::GzDecoder::new(bytes.as_slice()).read_to_end(&mut plain).unwrap();
        plain[0] = b'b';
        let again = write_raw_gz(&plain);
        let err = read_tar_gz(again.as_slice()).unwrap_err();
        assert!(format!("{err:#}").contains("checksum"), "{err:#}");
    }

    fn write_raw_gz(bytes: &[u8]) -> Vec<u8> {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(bytes).unwrap();
        gz.finish().unwrap()
    }
}
