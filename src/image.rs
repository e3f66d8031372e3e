//! Rendered images: linear RGBA floats, row-major with y down.

use std::path::Path;

use crate::{Error, Result};

/// An RGBA float image: colour composited over the background, alpha the
/// accumulated opacity of the ray.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels, row-major, y down.
    pub pixels: Vec<[f32; 4]>,
}

impl Image {
    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }

    /// A digest of the float pixels' bits (64-bit FNV-1a, in hex): two
    /// renders with the same digest made the same image bit for bit, which
    /// a PNG's 8 bits cannot tell.
    pub fn digest(&self) -> String {
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for byte in self
            .pixels
            .iter()
            .flatten()
            .flat_map(|c| c.to_bits().to_le_bytes())
        {
            hash = (hash ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{hash:016x}")
    }

    /// 8-bit RGB (the colour is already over the background), rounded, clamped.
    pub fn to_rgb8(&self) -> image::RgbImage {
        let bytes = self
            .pixels
            .iter()
            .flat_map(|p| [p[0], p[1], p[2]])
            .map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        image::RgbImage::from_raw(self.width, self.height, bytes).expect("size matches")
    }

    /// Writes the float image as NumPy's .npy: float32, height x width x 4
    /// (RGBA), the top row first, as `pixels` holds it (`write_npy`).
    pub fn save_npy(&self, path: &Path) -> Result<()> {
        let shape = [self.height as u64, self.width as u64, 4];
        write_npy(path, &shape, bytemuck::cast_slice(&self.pixels))
    }

    /// Reads an image `save_npy` wrote (float32, height x width x 4).
    pub fn load_npy(path: &Path) -> Result<Image> {
        let fail = |why: String| Error::input(format!("{}: {why}", path.display()));
        let bytes = std::fs::read(path).map_err(|cause| Error::Io {
            path: path.display().to_string(),
            cause,
        })?;
        let file = npyz::NpyFile::new(&bytes[..]).map_err(|e| fail(e.to_string()))?;
        let (height, width) = match file.shape() {
            &[h, w, 4] if file.order() == npyz::Order::C => (h, w),
            shape => return Err(fail(format!("shape {shape:?} is not height x width x 4"))),
        };
        let (Ok(height), Ok(width)) = (u32::try_from(height), u32::try_from(width)) else {
            return Err(fail(format!("{height}x{width} pixels")));
        };
        let values: Vec<f32> = file.into_vec().map_err(|e| fail(e.to_string()))?;
        let pixels = values
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect();
        Ok(Image {
            width,
            height,
            pixels,
        })
    }

    /// Writes an 8-bit RGB PNG.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        self.to_rgb8().save(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            cause: std::io::Error::other(e),
        })
    }
}

/// Writes `values` as NumPy's .npy array of `shape` (float32, C order),
/// through `npyz`: to a file beside `path`, renamed when complete, so no
/// half-written file is left.
pub fn write_npy(path: &Path, shape: &[u64], values: &[f32]) -> Result<()> {
    use npyz::WriterBuilder;
    if shape.iter().product::<u64>() != values.len() as u64 {
        return Err(Error::input(format!(
            "{} values do not fill an array of shape {shape:?}",
            values.len()
        )));
    }
    let partial = path.with_extension("npy.partial");
    let write = || -> std::io::Result<()> {
        let file = std::io::BufWriter::new(std::fs::File::create(&partial)?);
        let mut writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(file)
            .begin_nd()?;
        writer.extend(values.iter().copied())?;
        writer.finish()?;
        std::fs::rename(&partial, path)
    };
    write().map_err(|cause| {
        let _ = std::fs::remove_file(&partial);
        Error::Io {
            path: path.display().to_string(),
            cause,
        }
    })
}
