//! `sensor_msgs/Image` to a gray image: `mono8` is copied row by row (honouring `step`), `rgb8` and `bgr8`
//! are converted to luma with the Rec. 709 weights of [`vision::image::RgbImage::to_gray`].

use crate::msg::Image;
use vision::GrayImage;

/// Why an image message cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The encoding is not one the node reads.
    #[error("image encoding `{0}` is not supported; publish mono8, rgb8 or bgr8")]
    Encoding(String),
    /// The image has no pixels.
    #[error("the image is empty ({0}x{1})")]
    Empty(u32, u32),
    /// `step` or `data` do not match the size.
    #[error("image of {width}x{height} {encoding} with step {step} needs {need} bytes, got {got}")]
    Size {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Encoding.
        encoding: String,
        /// Bytes per row.
        step: u32,
        /// Bytes needed.
        need: usize,
        /// Bytes given.
        got: usize,
    },
}

/// The byte offsets of red, green and blue in a 3-byte pixel of `encoding`; `None` for mono8.
fn channels(encoding: &str) -> Result<Option<[usize; 3]>, DecodeError> {
    match encoding {
        "mono8" | "8UC1" => Ok(None),
        "rgb8" => Ok(Some([0, 1, 2])),
        "bgr8" => Ok(Some([2, 1, 0])),
        other => Err(DecodeError::Encoding(other.to_string())),
    }
}

/// Decodes `msg` into `out` (resized to the message's size; reuses its buffer).
pub fn decode_into(msg: &Image, out: &mut GrayImage) -> Result<(), DecodeError> {
    let rgb = channels(&msg.encoding)?;
    let (w, h) = (msg.width as usize, msg.height as usize);
    if w == 0 || h == 0 {
        return Err(DecodeError::Empty(msg.width, msg.height));
    }
    let bpp = if rgb.is_some() { 3 } else { 1 };
    let step = msg.step as usize;
    let need = step.saturating_mul(h - 1).saturating_add(w * bpp);
    if step < w * bpp || msg.data.len() < need {
        return Err(DecodeError::Size {
            width: msg.width,
            height: msg.height,
            encoding: msg.encoding.clone(),
            step: msg.step,
            need,
            got: msg.data.len(),
        });
    }
    if out.width() != w || out.height() != h {
        *out = GrayImage::filled(w, h, 0);
    }
    let dst = out.data_mut();
    for v in 0..h {
        let src = &msg.data[v * step..v * step + w * bpp];
        let row = &mut dst[v * w..(v + 1) * w];
        match rgb {
            None => row.copy_from_slice(src),
            Some([0, _, _]) => luma::<0, 2>(row, src),
            Some(_) => luma::<2, 0>(row, src),
        }
    }
    Ok(())
}

/// The Rec. 709 luma of 3-byte pixels with red at byte `R` and blue at byte `B` (green in the middle), as
/// `RgbImage::to_gray` computes it; the channel order fixed at compile time and `floor(y + 0.5)` (y ≥ 0)
/// instead of `round` let the loop vectorize.
fn luma<const R: usize, const B: usize>(row: &mut [u8], src: &[u8]) {
    for (o, p) in row.iter_mut().zip(src.chunks_exact(3)) {
        let y = 0.2126 * p[R] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[B] as f32;
        *o = (y + 0.5) as u8;
    }
}

/// Encodes a gray image as a `mono8` message body (`step` = width).
pub fn encode_mono8(img: &GrayImage, header: crate::msg::Header) -> Image {
    Image {
        header,
        height: img.height() as u32,
        width: img.width() as u32,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: img.width() as u32,
        data: img.data().to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vision::image::RgbImage;

    fn msg(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>) -> Image {
        Image { encoding: encoding.into(), width, height, step, data, ..Default::default() }
    }

    #[test]
    fn mono8_with_padded_rows_drops_the_padding() {
        // 3x2, step 5: two padding bytes per row.
        let m = msg("mono8", 3, 2, 5, vec![1, 2, 3, 99, 99, 4, 5, 6, 99, 99]);
        let mut g = GrayImage::filled(1, 1, 0);
        decode_into(&m, &mut g).unwrap();
        assert_eq!(g.data(), &[1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn rgb8_and_bgr8_give_the_luma_of_the_vision_crate() {
        // Every value in every channel, with the others varied, plus the extremes.
        let mut rgb: Vec<u8> = (0..256 * 3)
            .flat_map(|i| [(i % 256) as u8, (i * 37 % 256) as u8, (i * 101 % 256) as u8])
            .collect();
        rgb.extend_from_slice(&[255, 255, 255, 0, 0, 0, 255, 0, 255, 0, 255, 0]);
        let (w, h) = (rgb.len() / 3 / 4, 4);
        let expected = RgbImage::from_vec(w, h, rgb.clone()).unwrap().to_gray();
        let mut g = GrayImage::filled(1, 1, 0);
        let step = 3 * w as u32;
        decode_into(&msg("rgb8", w as u32, h as u32, step, rgb.clone()), &mut g).unwrap();
        assert_eq!(g, expected);
        let bgr: Vec<u8> = rgb.chunks_exact(3).flat_map(|p| [p[2], p[1], p[0]]).collect();
        decode_into(&msg("bgr8", w as u32, h as u32, step, bgr), &mut g).unwrap();
        assert_eq!(g, expected);
    }

    #[test]
    fn bad_messages_are_errors() {
        let mut g = GrayImage::filled(1, 1, 0);
        assert!(matches!(
            decode_into(&msg("yuv422", 2, 2, 4, vec![0; 8]), &mut g),
            Err(DecodeError::Encoding(_))
        ));
        assert!(matches!(
            decode_into(&msg("mono8", 2, 2, 2, vec![0; 3]), &mut g),
            Err(DecodeError::Size { .. })
        ));
        assert!(matches!(
            decode_into(&msg("rgb8", 2, 2, 4, vec![0; 16]), &mut g),
            Err(DecodeError::Size { .. })
        ));
        assert!(matches!(decode_into(&msg("mono8", 0, 2, 0, vec![]), &mut g), Err(DecodeError::Empty(0, 2))));
    }

    #[test]
    fn mono8_round_trips() {
        let g = GrayImage::from_vec(3, 2, vec![9, 8, 7, 6, 5, 4]).unwrap();
        let m = encode_mono8(&g, Default::default());
        let mut back = GrayImage::filled(1, 1, 0);
        decode_into(&m, &mut back).unwrap();
        assert_eq!(back, g);
    }
}
