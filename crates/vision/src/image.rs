//! 8-bit grayscale and RGB images, row-major, and their I/O (PNG, JPEG, PGM/PPM) through the `image` crate.
//!
//! Pixel `(u, v)` = column `u`, row `v`; its centre is at the integer coordinates `(u, v)` (docs/CONVENTIONS.md).

use std::path::Path;

/// Reasons an image cannot be made, read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be opened or decoded (missing, not an image, truncated, unsupported format).
    #[error("cannot read image `{path}`: {reason}")]
    Unreadable {
        /// The file's path.
        path: String,
        /// What the decoder or the file system said.
        reason: String,
    },
    /// The image has no pixels.
    #[error("image `{0}` is empty (0 pixels); give an image with at least one pixel")]
    Empty(String),
    /// The pixel buffer does not match the size.
    #[error("pixel buffer of {len} bytes does not match {width}x{height}x{channels}")]
    SizeMismatch {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// Channels per pixel.
        channels: usize,
        /// Bytes given.
        len: usize,
    },
    /// The image has more pixels than the decoder's budget ([`MAX_DECODED_PIXELS`]), read from its header
    /// before anything is decoded.
    #[error(
        "image `{path}` is {width}x{height} pixels; at most {max} pixels are decoded (e.g. 8192x4882); give a smaller image"
    )]
    TooLarge {
        /// The file's path.
        path: String,
        /// Width in the header, pixels.
        width: u32,
        /// Height in the header, pixels.
        height: u32,
        /// The budget, pixels.
        max: u64,
    },
    /// The image could not be written.
    #[error("cannot write image `{path}`: {reason}")]
    Unwritable {
        /// The file's path.
        path: String,
        /// What the encoder or the file system said.
        reason: String,
    },
}

/// The decoded-pixel budget of every image read ([`GrayImage::open`], [`GrayImage::decode`]): 40 million
/// pixels (an 8K UHD frame is 33 million), about 0.4 GB of working memory in the localization.
pub const MAX_DECODED_PIXELS: u64 = 40_000_000;

/// Decodes an image after checking its header's size against [`MAX_DECODED_PIXELS`]; the decoder's own
/// allocation limit is set as well, so a header that lies cannot make it allocate more.
fn decode_within_budget<R: std::io::BufRead + std::io::Seek>(
    open: impl Fn() -> Result<::image::ImageReader<R>, std::io::Error>,
    name: &str,
) -> Result<::image::DynamicImage, ImageError> {
    let unreadable = |reason: String| ImageError::Unreadable { path: name.to_string(), reason };
    let reader = || {
        open()
            .map_err(|e| unreadable(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| unreadable(e.to_string()))
    };
    let (width, height) = reader()?.into_dimensions().map_err(|e| unreadable(e.to_string()))?;
    if width == 0 || height == 0 {
        return Err(ImageError::Empty(name.to_string()));
    }
    if width as u64 * height as u64 > MAX_DECODED_PIXELS {
        return Err(ImageError::TooLarge { path: name.to_string(), width, height, max: MAX_DECODED_PIXELS });
    }
    let mut limits = ::image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    // The largest decoded buffer: 16-bit RGBA.
    limits.max_alloc = Some(8 * MAX_DECODED_PIXELS);
    let mut r = reader()?;
    r.limits(limits);
    r.decode().map_err(|e| unreadable(e.to_string()))
}

/// The width and height of an image file from its header only (nothing is decoded).
pub fn dimensions(path: impl AsRef<Path>) -> Result<(u32, u32), ImageError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let unreadable = |reason: String| ImageError::Unreadable { path: name.clone(), reason };
    ::image::ImageReader::open(path)
        .map_err(|e| unreadable(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| unreadable(e.to_string()))?
        .into_dimensions()
        .map_err(|e| unreadable(e.to_string()))
}

/// An 8-bit grayscale image, row-major, `data[v * width + u]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl GrayImage {
    /// A `width × height` image filled with `value`.
    pub fn filled(width: usize, height: usize, value: u8) -> Self {
        Self { width, height, data: vec![value; width * height] }
    }

    /// An image from row-major pixels; an error when `data.len() != width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Result<Self, ImageError> {
        if data.len() != width * height {
            return Err(ImageError::SizeMismatch { width, height, channels: 1, len: data.len() });
        }
        Ok(Self { width, height, data })
    }

    /// Width, pixels.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major pixels.
    #[inline]
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The row-major pixels, mutable.
    #[inline]
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The pixel at column `u`, row `v` (panics outside the image, like slice indexing).
    #[inline]
    pub fn get(&self, u: usize, v: usize) -> u8 {
        self.data[v * self.width + u]
    }

    /// Sets the pixel at column `u`, row `v`.
    #[inline]
    pub fn set(&mut self, u: usize, v: usize, value: u8) {
        self.data[v * self.width + u] = value;
    }

    /// Row `v` as a slice.
    #[inline]
    pub fn row(&self, v: usize) -> &[u8] {
        &self.data[v * self.width..(v + 1) * self.width]
    }

    /// Reads a PNG, JPEG, PGM or PPM file (colour is converted to luma); an error when unreadable or empty.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ImageError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let img = decode_within_budget(|| ::image::ImageReader::open(path), &name)?;
        let luma = img.to_luma8();
        let (w, h) = (luma.width() as usize, luma.height() as usize);
        if w == 0 || h == 0 {
            return Err(ImageError::Empty(name));
        }
        Self::from_vec(w, h, luma.into_raw())
    }

    /// Decodes an in-memory PNG, JPEG, PGM or PPM file.
    pub fn decode(bytes: &[u8]) -> Result<Self, ImageError> {
        let name = "<memory>".to_string();
        let img = decode_within_budget(|| Ok(::image::ImageReader::new(std::io::Cursor::new(bytes))), &name)?;
        let luma = img.to_luma8();
        let (w, h) = (luma.width() as usize, luma.height() as usize);
        if w == 0 || h == 0 {
            return Err(ImageError::Empty(name));
        }
        Self::from_vec(w, h, luma.into_raw())
    }

    /// Writes the image; the format follows the extension (`.png`, `.pgm`, `.jpg`/`.jpeg`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ImageError> {
        save_buffer(path.as_ref(), &self.data, self.width, self.height, ::image::ExtendedColorType::L8)
    }
}

/// An 8-bit RGB image, row-major, `data[3 (v * width + u) + c]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl RgbImage {
    /// An image from row-major interleaved RGB pixels; an error when `data.len() != 3 width height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Result<Self, ImageError> {
        if data.len() != 3 * width * height {
            return Err(ImageError::SizeMismatch { width, height, channels: 3, len: data.len() });
        }
        Ok(Self { width, height, data })
    }

    /// Width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The interleaved RGB bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The pixel `[r, g, b]` at column `u`, row `v`.
    pub fn get(&self, u: usize, v: usize) -> [u8; 3] {
        let i = 3 * (v * self.width + u);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Luma of every pixel ([`luma_into`]: Rec. 709 weights, the nearest gray level).
    pub fn to_gray(&self) -> GrayImage {
        let mut data = vec![0; self.width * self.height];
        luma_into(&mut data, &self.data, ChannelOrder::Rgb);
        GrayImage { width: self.width, height: self.height, data }
    }

    /// Writes the image; the format follows the extension (`.png`, `.ppm`, `.jpg`/`.jpeg`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ImageError> {
        save_buffer(path.as_ref(), &self.data, self.width, self.height, ::image::ExtendedColorType::Rgb8)
    }
}

/// The byte order of a 3-byte colour pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelOrder {
    /// Red, green, blue (`rgb8`).
    Rgb,
    /// Blue, green, red (`bgr8`).
    Bgr,
}

/// The Rec. 709 luma weights (0.2126, 0.7152, 0.0722) in units of 2^-[`LUMA_SHIFT`], summing to 2^LUMA_SHIFT
/// (white stays 255). 2^20 is the smallest scale whose rounded luma is within 0.5 of the exact value for every
/// RGB triple: at 2^16 the best weights miss by up to 0.5012.
const LUMA_WEIGHTS: [u32; 3] = [222_927, 749_941, 75_708];
const LUMA_SHIFT: u32 = 20;

/// The luma of 3-byte pixels `src` into `dst` (one byte per pixel, `min(dst.len(), src.len() / 3)` pixels):
/// `Y = 0.2126 R + 0.7152 G + 0.0722 B` rounded to the nearest gray level, in fixed point, so that the gray
/// level is within 0.5 of the exact value for every triple. The one luma conversion of the workspace
/// (an AVX2 build is chosen at run time: 0.13 ms of CPU for 640x480 where an `f32` loop takes 0.92 ms,
/// `crates/ros2/benches/decode.rs`).
pub fn luma_into(dst: &mut [u8], src: &[u8], order: ChannelOrder) {
    crate::simd::avx2_or_generic!(luma_generic(dst: &mut [u8], src: &[u8], order: ChannelOrder) -> ())
}

/// The body of [`luma_into`]: the channel order fixed at compile time so that the loop vectorizes.
#[inline(always)]
fn luma_generic(dst: &mut [u8], src: &[u8], order: ChannelOrder) {
    #[inline(always)]
    fn rows<const R: usize, const B: usize>(dst: &mut [u8], src: &[u8]) {
        let [wr, wg, wb] = LUMA_WEIGHTS;
        for (o, p) in dst.iter_mut().zip(src.as_chunks::<3>().0) {
            let y = wr * p[R] as u32 + wg * p[1] as u32 + wb * p[B] as u32 + (1 << (LUMA_SHIFT - 1));
            *o = (y >> LUMA_SHIFT) as u8;
        }
    }
    match order {
        ChannelOrder::Rgb => rows::<0, 2>(dst, src),
        ChannelOrder::Bgr => rows::<2, 0>(dst, src),
    }
}

fn save_buffer(
    path: &Path,
    data: &[u8],
    width: usize,
    height: usize,
    colour: ::image::ExtendedColorType,
) -> Result<(), ImageError> {
    let name = path.display().to_string();
    if width == 0 || height == 0 {
        return Err(ImageError::Empty(name));
    }
    ::image::save_buffer(path, data, width as u32, height as u32, colour)
        .map_err(|e| ImageError::Unwritable { path: name, reason: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> GrayImage {
        let mut img = GrayImage::filled(7, 5, 0);
        for v in 0..5 {
            for u in 0..7 {
                img.set(u, v, (u * 30 + v * 7) as u8);
            }
        }
        img
    }

    #[test]
    fn png_and_pgm_round_trip_exactly() {
        let dir = std::env::temp_dir().join(format!("servograsp-image-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = ramp();
        for ext in ["png", "pgm"] {
            let p = dir.join(format!("ramp.{ext}"));
            img.save(&p).unwrap();
            assert_eq!(GrayImage::open(&p).unwrap(), img, "{ext}");
        }
        let jpg = dir.join("ramp.jpg");
        img.save(&jpg).unwrap();
        let back = GrayImage::open(&jpg).unwrap();
        assert_eq!((back.width(), back.height()), (7, 5));
        let rgb = RgbImage::from_vec(2, 1, vec![255, 0, 0, 10, 20, 30]).unwrap();
        let p = dir.join("rgb.ppm");
        rgb.save(&p).unwrap();
        let g = GrayImage::open(&p).unwrap();
        assert_eq!(g.width(), 2);
        assert!((g.get(0, 0) as i32 - 54).abs() <= 1, "luma of red: {}", g.get(0, 0));
        assert_eq!(rgb.to_gray().get(0, 0), g.get(0, 0));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Every RGB triple, in both channel orders, by the run-time choice and the portable loop: the gray level
    /// is within 0.5 of the exact Rec. 709 luma, against an `f64` reference and in exact integers
    /// (`|10000 Y - (2126 R + 7152 G + 722 B)| <= 5000`, which decides the ties that `f64` cannot).
    #[test]
    fn luma_is_within_half_a_level_of_rec_709_for_every_triple() {
        let n = 1 << 16;
        let (mut rgb, mut bgr) = (vec![0u8; 3 * n], vec![0u8; 3 * n]);
        let (mut y, mut y_bgr, mut y_generic) = (vec![0u8; n], vec![0u8; n], vec![0u8; n]);
        for r in 0..=255u8 {
            for (i, (p, q)) in rgb.chunks_exact_mut(3).zip(bgr.chunks_exact_mut(3)).enumerate() {
                let (g, b) = ((i >> 8) as u8, i as u8);
                p.copy_from_slice(&[r, g, b]);
                q.copy_from_slice(&[b, g, r]);
            }
            luma_into(&mut y, &rgb, ChannelOrder::Rgb);
            luma_into(&mut y_bgr, &bgr, ChannelOrder::Bgr);
            luma_generic(&mut y_generic, &rgb, ChannelOrder::Rgb);
            for (i, &out) in y.iter().enumerate() {
                let (g, b) = ((i >> 8) as i64, (i & 255) as i64);
                let exact = 2126 * r as i64 + 7152 * g + 722 * b;
                assert!((10_000 * out as i64 - exact).abs() <= 5000, "({r}, {g}, {b}) gave {out}");
                let reference = 0.2126 * r as f64 + 0.7152 * g as f64 + 0.0722 * b as f64;
                assert!((out as f64 - reference).abs() <= 0.5 + 1e-9, "({r}, {g}, {b}) gave {out}");
            }
            assert_eq!(y, y_bgr, "red {r}");
            assert_eq!(y, y_generic, "red {r}");
        }
        let white = RgbImage::from_vec(2, 1, vec![255; 6]).unwrap().to_gray();
        assert_eq!(white.data(), &[255, 255]);
    }

    #[test]
    fn unreadable_and_empty_images_are_errors() {
        assert!(matches!(GrayImage::open("/nonexistent/x.png"), Err(ImageError::Unreadable { .. })));
        assert!(matches!(GrayImage::decode(b"not an image"), Err(ImageError::Unreadable { .. })));
        // A PGM header declaring 0 x 0 pixels.
        match GrayImage::decode(b"P5\n0 0\n255\n") {
            Err(ImageError::Empty(_)) | Err(ImageError::Unreadable { .. }) => {}
            other => panic!("expected an error, got {other:?}"),
        }
        assert!(GrayImage::from_vec(3, 3, vec![0; 8]).is_err());
        // A 20000 x 20000 header is refused before any pixel is decoded.
        match GrayImage::decode(b"P5\n20000 20000\n255\n") {
            Err(ImageError::TooLarge { width: 20000, height: 20000, .. }) => {}
            other => panic!("expected TooLarge, got {other:?}"),
        }
        let e = GrayImage::filled(0, 0, 0).save(std::env::temp_dir().join("servograsp-empty.png"));
        assert!(matches!(e, Err(ImageError::Empty(_))));
    }
}
