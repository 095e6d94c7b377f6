//! The servo node's decode of a 640x480 `sensor_msgs/Image` (mono8, rgb8, bgr8) into its gray image, from the
//! sample's CDR bytes as the DDS reader hands them over: `cdr_to_gray` is the node's path
//! (`decode::ImageSeed`: the pixels decoded where they lie); `owned_then_gray` deserializes an owned
//! `msg::Image` first (a 307 or 921 KB `Vec` per frame) and then decodes it (`decode::decode_into`).
//! `luma_640x480/*` is the conversion alone: `vision::image::luma_into` (fixed point) against an `f32` loop
//! of the same Rec. 709 weights. Each target runs in wall time (group `decode`) and in the thread's CPU time
//! (group `cpu/decode`, `benchtime::CpuTime`), which on a loaded machine leaves out the waits for a core.
//!
//! `cargo bench -p servograsp-ros2 --bench decode -- --warm-up-time 1 --measurement-time 3`

use byteorder::LittleEndian;
use criterion::Criterion;
use criterion::measurement::Measurement;
use geometry::Intrinsics;
use ros2::camera::Camera;
use ros2::decode::{ImageFrame, ImageSeed, decode_into};
use ros2::msg::Image;
use ros2::rectify::Rectifier;
use ros2_client::dds::rustdds::serialization::{CdrDeserializer, from_bytes, to_vec};
use serde::de::DeserializeSeed;
use std::cell::RefCell;
use std::hint::black_box;
use vision::GrayImage;
use vision::image::{ChannelOrder, luma_into};

const W: usize = 640;
const H: usize = 480;

/// A 640x480 frame of `encoding` with varied pixels (the decode does not depend on the content).
fn frame(encoding: &str) -> Image {
    let bpp = if encoding == "mono8" { 1 } else { 3 };
    let data = (0..W * H * bpp).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    Image {
        encoding: encoding.into(),
        width: W as u32,
        height: H as u32,
        step: (W * bpp) as u32,
        data,
        ..Default::default()
    }
}

/// The previous conversion, for comparison: `f32` weights, `floor(y + 0.5)`.
fn luma_f32(row: &mut [u8], src: &[u8]) {
    for (o, p) in row.iter_mut().zip(src.chunks_exact(3)) {
        let y = 0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32;
        *o = (y + 0.5) as u8;
    }
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let mut group = c.benchmark_group(format!("{prefix}decode"));
    for encoding in ["mono8", "rgb8", "bgr8"] {
        let bytes = to_vec::<_, LittleEndian>(&frame(encoding)).expect("an image serializes");
        let gray = RefCell::new(GrayImage::filled(W, H, 0));
        group.bench_function(format!("{encoding}_cdr_to_gray"), |b| {
            b.iter(|| {
                let mut de = CdrDeserializer::<LittleEndian>::new(black_box(&bytes));
                let f: ImageFrame = ImageSeed { gray: Some(&gray) }.deserialize(&mut de).expect("decodes");
                black_box(f.decoded)
            })
        });
        let mut out = GrayImage::filled(W, H, 0);
        group.bench_function(format!("{encoding}_owned_then_gray"), |b| {
            b.iter(|| {
                let (msg, _) = from_bytes::<Image, LittleEndian>(black_box(&bytes)).expect("deserializes");
                black_box(decode_into(&msg, &mut out))
            })
        });
    }
    let rgb = frame("rgb8").data;
    let mut out = vec![0u8; W * H];
    group.bench_function("luma_640x480/fixed_point", |b| {
        b.iter(|| luma_into(&mut out, black_box(&rgb), ChannelOrder::Rgb))
    });
    group.bench_function("luma_640x480/f32", |b| b.iter(|| luma_f32(&mut out, black_box(&rgb))));
    // A distorted camera's frames are made pinhole before the runtime sees them (`rectify`).
    let camera = Camera {
        intrinsics: Intrinsics::new(800.0, 800.0, 319.5, 239.5, W as u32, H as u32),
        d: [-0.25, 0.08, 0.001, -0.001, 0.0],
    };
    let map = Rectifier::new(&camera, W, H);
    let (src, mut pinhole) =
        (GrayImage::from_vec(W, H, rgb[..W * H].to_vec()).expect("640x480"), GrayImage::filled(W, H, 0));
    group.bench_function("rectify_640x480/apply", |b| b.iter(|| map.apply(black_box(&src), &mut pinhole)));
    group.sample_size(10);
    group.bench_function("rectify_640x480/map", |b| b.iter(|| Rectifier::new(black_box(&camera), W, H)));
    group.finish();
}

benchtime::prefixed_main!(bench);
