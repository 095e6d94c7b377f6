//! `servograsp render`: render the built-in default scene to an image file.

use crate::error::CliError;
use crate::io::print_json;
use sim::render::{RenderOptions, Renderer, default_scene, disk_image_centre};

/// Render the default scene (table, object, clutter, gripper with 4 marks) seen by the fixed camera.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Output image (.png, .pgm/.ppm or .jpg).
    #[arg(long)]
    pub out: String,
    /// Gaussian noise, gray levels.
    #[arg(long, default_value_t = 2.0)]
    pub noise: f32,
    /// Gaussian blur, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub blur: f32,
    /// Radial distortion k1.
    #[arg(long, default_value_t = 0.0)]
    pub k1: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write RGB instead of grayscale.
    #[arg(long)]
    pub rgb: bool,
}

#[derive(serde::Serialize)]
struct Output<'a> {
    out: &'a str,
    width: u32,
    height: u32,
    /// Analytic image centres of the marks B_1..B_4 (without distortion).
    marks: Vec<Option<[f64; 2]>>,
}

/// Runs the subcommand.
pub fn run(args: RenderArgs) -> Result<(), CliError> {
    let d = default_scene();
    let opts = RenderOptions {
        noise_sigma: args.noise,
        blur_sigma: args.blur,
        distortion: [args.k1, 0.0],
        seed: args.seed,
    };
    let mut r = Renderer::new();
    let bad = |e: sim::render::RenderError| CliError::BadInput(format!("{e}; check --noise, --blur, --k1"));
    let written = if args.rgb {
        r.render_rgb(&d.scene, &opts).map_err(bad)?.save(&args.out)
    } else {
        r.render_gray(&d.scene, &opts).map_err(bad)?.save(&args.out)
    };
    written.map_err(|e| CliError::BadInput(format!("{e}; check --out")))?;
    let cam = &d.scene.camera_T_world;
    let k = &d.scene.intrinsics;
    let marks = d
        .scene
        .disks
        .iter()
        .map(|disk| {
            disk_image_centre(k, &(cam * disk.centre), &(cam.rotation * disk.normal), disk.radius)
                .map(|p| [p.x, p.y])
        })
        .collect();
    print_json(&Output { out: &args.out, width: k.width, height: k.height, marks })
}
