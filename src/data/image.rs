//! Raster images of a scene: RGB in [0, 1] as f32 and binary masks, PNG decoding (8/16-bit,
//! grey, RGB, RGBA; JPEG too) and encoding, and integer downscaling (area average for colour, majority for
//! masks).

use std::path::Path;

use crate::error::{Error, Result};

/// A row-major W×H grid of pixels; pixel (col, row) is `data[row * width + col]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid<T> {
    pub width: u32,
    pub height: u32,
    pub data: Vec<T>,
}

/// Linear-in-file RGB (no gamma change: values are the PNG's code values / max).
pub type RgbImage = Grid<[f32; 3]>;
/// `true` = object (foreground).
pub type Mask = Grid<bool>;

impl<T: Copy> Grid<T> {
    /// A grid filled with `value`.
    pub fn filled(width: u32, height: u32, value: T) -> Self {
        Grid {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }

    pub fn get(&self, col: u32, row: u32) -> T {
        self.data[row as usize * self.width as usize + col as usize]
    }

    /// Integer downscaling: each output pixel combines a factor × factor block with `reduce`;
    /// the right and bottom remainders (when the size is not a multiple) are cropped, which keeps
    /// the pixel-centre mapping x' = (x + ½)/n − ½ exact.
    fn downscaled_with<U>(&self, factor: u32, reduce: impl Fn(&[T]) -> U) -> Grid<U> {
        let (w, h) = (self.width / factor, self.height / factor);
        let mut block = Vec::with_capacity((factor * factor) as usize);
        let mut data = Vec::with_capacity(w as usize * h as usize);
        for row in 0..h {
            for col in 0..w {
                block.clear();
                for dy in 0..factor {
                    for dx in 0..factor {
                        block.push(self.get(col * factor + dx, row * factor + dy));
                    }
                }
                data.push(reduce(&block));
            }
        }
        Grid {
            width: w,
            height: h,
            data,
        }
    }
}

impl RgbImage {
    /// Area-average downscaling by an integer factor.
    pub fn downscaled(&self, factor: u32) -> RgbImage {
        let inv = 1.0 / (factor * factor) as f32;
        self.downscaled_with(factor, |values| {
            let mut sum = [0.0f32; 3];
            for v in values {
                for c in 0..3 {
                    sum[c] += v[c];
                }
            }
            sum.map(|s| s * inv)
        })
    }
}

impl Mask {
    /// Downscaling by an integer factor: an output pixel is object when at least half of its
    /// block is.
    pub fn downscaled(&self, factor: u32) -> Mask {
        let half = factor * factor;
        self.downscaled_with(factor, |values| {
            2 * values.iter().filter(|&&m| m).count() as u32 >= half
        })
    }

    /// Fraction of object pixels.
    pub fn coverage(&self) -> f64 {
        if self.data.is_empty() {
            return 0.0;
        }
        self.data.iter().filter(|&&m| m).count() as f64 / self.data.len() as f64
    }

    /// Whether any object pixel lies on the first or last row or column.
    pub fn touches_border(&self) -> bool {
        let (w, h) = (self.width, self.height);
        (0..w).any(|c| self.get(c, 0) || self.get(c, h - 1))
            || (0..h).any(|r| self.get(0, r) || self.get(w - 1, r))
    }
}

/// The decoded content of one PNG: RGB in [0, 1] and the alpha channel when the file has one.
pub struct DecodedPng {
    pub rgb: RgbImage,
    pub alpha: Option<Grid<f32>>,
}

/// Decodes a PNG (any bit depth; grey is expanded to RGB), or a JPEG.
pub fn read_png(path: &Path) -> Result<DecodedPng> {
    let img = open_image(path)?.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })?;
    let has_alpha = img.color().has_alpha();
    let rgba = img.into_rgba32f();
    let (width, height) = rgba.dimensions();
    let pixels = rgba.pixels();
    let rgb = Grid {
        width,
        height,
        data: pixels.clone().map(|p| [p.0[0], p.0[1], p.0[2]]).collect(),
    };
    let alpha = has_alpha.then(|| Grid {
        width,
        height,
        data: pixels.map(|p| p.0[3]).collect(),
    });
    Ok(DecodedPng { rgb, alpha })
}

/// A reader of the image file at `path`, its format guessed from its first bytes.
fn open_image(path: &Path) -> Result<image::ImageReader<std::io::BufReader<std::fs::File>>> {
    image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))
}

/// The width and height of an image file, from its header alone.
pub fn image_size(path: &Path) -> Result<(u32, u32)> {
    open_image(path)?
        .into_dimensions()
        .map_err(|source| Error::Image {
            path: path.to_path_buf(),
            source,
        })
}

/// Reads a mask PNG as IDR does: the first channel above half of its range is object.
pub fn read_mask_png(path: &Path) -> Result<Mask> {
    let decoded = read_png(path)?;
    let rgb = decoded.rgb;
    Ok(Grid {
        width: rgb.width,
        height: rgb.height,
        data: rgb.data.iter().map(|p| p[0] > 0.5).collect(),
    })
}

/// Composites `rgb` over a constant background colour with `alpha` (straight alpha).
pub fn composite(rgb: &RgbImage, alpha: &Grid<f32>, background: [f32; 3]) -> RgbImage {
    Grid {
        width: rgb.width,
        height: rgb.height,
        data: rgb
            .data
            .iter()
            .zip(&alpha.data)
            .map(|(p, &a)| [0, 1, 2].map(|c| p[c] * a + background[c] * (1.0 - a)))
            .collect(),
    }
}

fn save(
    path: &Path,
    width: u32,
    height: u32,
    color: image::ExtendedColorType,
    bytes: &[u8],
) -> Result<()> {
    image::save_buffer(path, bytes, width, height, color).map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes an 8-bit RGB PNG (values clamped to [0, 1] and rounded).
pub fn write_rgb_png(path: &Path, img: &RgbImage) -> Result<()> {
    let bytes: Vec<u8> = img
        .data
        .iter()
        .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect();
    save(
        path,
        img.width,
        img.height,
        image::ExtendedColorType::Rgb8,
        &bytes,
    )
}

/// Writes an 8-bit grey PNG with object = 255, background = 0.
pub fn write_mask_png(path: &Path, mask: &Mask) -> Result<()> {
    let bytes: Vec<u8> = mask.data.iter().map(|&m| if m { 255 } else { 0 }).collect();
    save(
        path,
        mask.width,
        mask.height,
        image::ExtendedColorType::L8,
        &bytes,
    )
}

/// Writes three f32 channels (R, G, B) per pixel as OpenEXR (normals, linear colour).
pub fn write_exr_rgb(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    let w = width as usize;
    exr::prelude::write_rgb_file(path, w, height as usize, |x, y| {
        let p = pixels[y * w + x];
        (p[0], p[1], p[2])
    })
    .map_err(|e| Error::data(path, format!("cannot write EXR: {e}")))
}

/// Writes one f32 channel named `channel` (e.g. "Z" for depth) as OpenEXR.
pub fn write_exr_scalar(
    path: &Path,
    width: u32,
    height: u32,
    channel: &str,
    values: &[f32],
) -> Result<()> {
    use exr::prelude::*;
    let w = width as usize;
    let channels = SpecificChannels::build()
        .with_channel(channel)
        .with_pixel_fn(|Vec2(x, y)| (values[y * w + x],));
    Image::from_channels((w, height as usize), channels)
        .write()
        .to_file(path)
        .map_err(|e| crate::error::Error::data(path, format!("cannot write EXR: {e}")))
}

/// Square dilation of a mask by `radius` pixels (two passes of a running maximum).
pub fn dilate(mask: &Mask, radius: u32) -> Mask {
    let (w, h, r) = (mask.width as i64, mask.height as i64, radius as i64);
    let pass = |src: &[bool], horizontal: bool| -> Vec<bool> {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                (-r..=r).any(|o| {
                    let (sx, sy) = if horizontal { (x + o, y) } else { (x, y + o) };
                    sx >= 0 && sy >= 0 && sx < w && sy < h && src[(sy * w + sx) as usize]
                })
            })
            .collect()
    };
    let data = pass(&pass(&mask.data, true), false);
    Mask {
        width: mask.width,
        height: mask.height,
        data,
    }
}
