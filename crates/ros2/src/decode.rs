//! `sensor_msgs/Image` to a gray image: `mono8` is copied row by row (honouring `step`), `rgb8` and `bgr8`
//! are converted to luma by [`vision::image::luma_into`] (Rec. 709 weights, the workspace's one conversion).
//!
//! The servo node decodes while the DDS sample is deserialized ([`ImageSeed`]): the pixels go from the
//! sample's CDR bytes straight into the node's gray image, with no copy of the message's data and no
//! allocation per frame.

use crate::msg::{Header, Image, RosType};
use serde::de::{DeserializeSeed, Deserializer, Error, SeqAccess, Visitor};
use std::cell::RefCell;
use vision::GrayImage;
use vision::image::{ChannelOrder, luma_into};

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

/// The channel order of a 3-byte pixel of `encoding`; `None` for mono8.
fn channels(encoding: &str) -> Result<Option<ChannelOrder>, DecodeError> {
    match encoding {
        "mono8" | "8UC1" => Ok(None),
        "rgb8" => Ok(Some(ChannelOrder::Rgb)),
        "bgr8" => Ok(Some(ChannelOrder::Bgr)),
        other => Err(DecodeError::Encoding(other.to_string())),
    }
}

/// The fields of an image message that say how its `data` is laid out.
#[derive(Debug, Clone, Copy)]
struct Layout<'a> {
    width: u32,
    height: u32,
    encoding: &'a str,
    step: u32,
}

/// Decodes the pixels `data` of `layout` into `out` (resized to the image's size; reuses its buffer).
fn decode_pixels(layout: Layout<'_>, data: &[u8], out: &mut GrayImage) -> Result<(), DecodeError> {
    let order = channels(layout.encoding)?;
    let (w, h) = (layout.width as usize, layout.height as usize);
    if w == 0 || h == 0 {
        return Err(DecodeError::Empty(layout.width, layout.height));
    }
    let bpp = if order.is_some() { 3 } else { 1 };
    let step = layout.step as usize;
    let need = step.saturating_mul(h - 1).saturating_add(w * bpp);
    if step < w * bpp || data.len() < need {
        return Err(DecodeError::Size {
            width: layout.width,
            height: layout.height,
            encoding: layout.encoding.to_string(),
            step: layout.step,
            need,
            got: data.len(),
        });
    }
    if out.width() != w || out.height() != h {
        *out = GrayImage::filled(w, h, 0);
    }
    let dst = out.data_mut();
    for (v, row) in dst.chunks_exact_mut(w).enumerate() {
        let src = &data[v * step..v * step + w * bpp];
        match order {
            None => row.copy_from_slice(src),
            Some(order) => luma_into(row, src, order),
        }
    }
    Ok(())
}

/// Decodes `msg` into `out` (resized to the message's size; reuses its buffer).
pub fn decode_into(msg: &Image, out: &mut GrayImage) -> Result<(), DecodeError> {
    let layout = Layout { width: msg.width, height: msg.height, encoding: &msg.encoding, step: msg.step };
    decode_pixels(layout, &msg.data, out)
}

/// A `sensor_msgs/Image` as the servo node takes it from the reader: every field but `data`, whose pixels
/// were decoded into the node's gray image as the sample was deserialized ([`ImageSeed`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageFrame {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding.
    pub encoding: String,
    /// Bytes per row.
    pub step: u32,
    /// `Some(Ok)` when the gray image holds this frame's pixels, `Some(Err)` when they cannot be used (the
    /// gray image is then unchanged), `None` when not decoded (no gray image given).
    pub decoded: Option<Result<(), DecodeError>>,
}

impl RosType for ImageFrame {
    const PACKAGE: &'static str = Image::PACKAGE;
    const NAME: &'static str = Image::NAME;
}

/// Deserializes a `sensor_msgs/Image` (its CDR layout, [`Image`]) into an [`ImageFrame`], decoding its
/// pixels from the serialized bytes (borrowed, not copied) into `gray` when one is given.
#[derive(Debug, Clone, Copy)]
pub struct ImageSeed<'a> {
    /// The gray image the pixels go to (resized to the message's size; its buffer reused); `None`: the
    /// pixels are skipped (a node that only answers with zero twists).
    pub gray: Option<&'a RefCell<GrayImage>>,
}

/// An [`ImageFrame`] with its pixels skipped (`decoded` is `None`).
impl<'de> serde::Deserialize<'de> for ImageFrame {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        ImageSeed { gray: None }.deserialize(d)
    }
}

const IMAGE_FIELDS: [&str; 7] = ["header", "height", "width", "encoding", "is_bigendian", "step", "data"];

impl<'de> DeserializeSeed<'de> for ImageSeed<'_> {
    type Value = ImageFrame;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<ImageFrame, D::Error> {
        d.deserialize_struct("Image", &IMAGE_FIELDS, self)
    }
}

impl<'de> Visitor<'de> for ImageSeed<'_> {
    type Value = ImageFrame;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a sensor_msgs/Image")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<ImageFrame, A::Error> {
        let missing = |i: usize| A::Error::invalid_length(i, &"the 7 fields of sensor_msgs/Image");
        let header: Header = seq.next_element()?.ok_or_else(|| missing(0))?;
        let height: u32 = seq.next_element()?.ok_or_else(|| missing(1))?;
        let width: u32 = seq.next_element()?.ok_or_else(|| missing(2))?;
        let encoding: String = seq.next_element()?.ok_or_else(|| missing(3))?;
        let _is_bigendian: u8 = seq.next_element()?.ok_or_else(|| missing(4))?;
        let step: u32 = seq.next_element()?.ok_or_else(|| missing(5))?;
        let pixels = Pixels { layout: Layout { width, height, encoding: &encoding, step }, seed: self };
        let decoded = seq.next_element_seed(pixels)?.ok_or_else(|| missing(6))?;
        Ok(ImageFrame { header, height, width, encoding, step, decoded })
    }
}

/// The `data` field of an image: one CDR octet sequence, decoded where it lies.
struct Pixels<'a, 'g> {
    layout: Layout<'a>,
    seed: ImageSeed<'g>,
}

impl Pixels<'_, '_> {
    fn decode(self, data: &[u8]) -> Option<Result<(), DecodeError>> {
        self.seed.gray.map(|g| decode_pixels(self.layout, data, &mut g.borrow_mut()))
    }
}

impl<'de> DeserializeSeed<'de> for Pixels<'_, '_> {
    type Value = Option<Result<(), DecodeError>>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_bytes(self)
    }
}

impl<'de> Visitor<'de> for Pixels<'_, '_> {
    type Value = Option<Result<(), DecodeError>>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("the image's bytes")
    }

    fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Self::Value, E> {
        Ok(self.decode(v))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        while let Some(b) = seq.next_element()? {
            v.push(b);
        }
        Ok(self.decode(&v))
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

    /// The node's path (CDR bytes through [`ImageSeed`]) against the owned message's: the same gray image and
    /// fields for every encoding, padded rows and bad messages; nothing decoded without a gray image.
    #[test]
    fn the_seed_decodes_the_cdr_bytes_as_decode_into_does() {
        use byteorder::LittleEndian;
        use ros2_client::dds::rustdds::serialization::{CdrDeserializer, to_vec};
        let rgb: Vec<u8> = (0..5 * 3 * 3 + 4).map(|i| (i * 53 % 256) as u8).collect();
        let mut cases = vec![
            msg("mono8", 3, 2, 5, vec![1, 2, 3, 99, 99, 4, 5, 6, 99, 99]),
            msg("rgb8", 5, 3, 17, rgb.clone()),
            msg("bgr8", 5, 3, 17, rgb.clone()),
            msg("bgr8", 5, 3, 17, rgb[..40].to_vec()),
            msg("yuv422", 2, 2, 4, vec![0; 8]),
        ];
        cases[1].header = Header { stamp: crate::msg::Time { sec: 3, nanosec: 7 }, frame_id: "cam".into() };
        for m in &cases {
            let bytes = to_vec::<_, LittleEndian>(m).unwrap();
            let mut expected = GrayImage::filled(1, 1, 7);
            let expected_result = decode_into(m, &mut expected);
            let gray = RefCell::new(GrayImage::filled(1, 1, 7));
            let seed = ImageSeed { gray: Some(&gray) };
            let frame = seed.deserialize(&mut CdrDeserializer::<LittleEndian>::new(&bytes)).unwrap();
            assert_eq!(frame.decoded, Some(expected_result), "{}", m.encoding);
            assert_eq!(*gray.borrow(), expected, "{}", m.encoding);
            assert_eq!(
                (&frame.header, frame.width, frame.height, &frame.encoding, frame.step),
                (&m.header, m.width, m.height, &m.encoding, m.step)
            );
            let (skipped, _) =
                ros2_client::dds::rustdds::serialization::from_bytes::<ImageFrame, LittleEndian>(&bytes)
                    .unwrap();
            assert_eq!(skipped, ImageFrame { decoded: None, ..frame });
        }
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
