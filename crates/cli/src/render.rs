//! `servograsp render`: render a scenario's first camera frame (the default scenario when none is given)
//! to an image file.

use crate::error::CliError;
use crate::io::{check_image_path, print_json, write_atomically};
use sim::render::{RenderOptions, Renderer, disk_image_centre};
use sim::scenario::Scenario;
use sim::simulate::{SimError, World};

/// Render a scenario's first frame (table, object, gripper with its 4 marks) seen by its true camera.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Scenario file (TOML); the built-in default when absent.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Output image (.png, .pgm/.ppm or .jpg).
    #[arg(long)]
    pub out: String,
    /// Gaussian noise, gray levels (the scenario's `camera.image_noise` when absent).
    #[arg(long)]
    pub noise: Option<f32>,
    /// Gaussian blur, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub blur: f32,
    /// Radial distortion k1.
    #[arg(long, default_value_t = 0.0)]
    pub k1: f64,
    /// Noise seed (the seed of the run's first frame when absent, so the image is the one the loop sees).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write RGB instead of grayscale.
    #[arg(long)]
    pub rgb: bool,
}

#[derive(serde::Serialize)]
struct Output<'a> {
    out: &'a str,
    width: u32,
    height: u32,
    /// Analytic image centres of the marks B_1..B_4 (without distortion; null when not in front).
    marks: Vec<Option<[f64; 2]>>,
}

/// Runs the subcommand.
pub fn run(args: RenderArgs) -> Result<(), CliError> {
    check_image_path("--out", &args.out)?;
    let scenario = match &args.scenario {
        Some(path) => crate::io::read_scenario(path)?,
        None => Scenario::default(),
    };
    let bad_scenario = |e: SimError| CliError::BadInput(format!("scenario: {e}"));
    let world = World::new(&scenario).map_err(bad_scenario)?;
    let start = sim::view::start_pose(&world).map_err(bad_scenario)?;
    let scene = sim::view::scene(&world, &start);
    let opts = RenderOptions {
        noise_sigma: args.noise.unwrap_or(scenario.camera.image_noise as f32),
        blur_sigma: args.blur,
        distortion: [args.k1, 0.0],
        seed: args.seed.unwrap_or_else(|| sim::observe::frame_seed(scenario.camera.seed, 0)),
    };
    let mut r = Renderer::new();
    let bad = |e: sim::render::RenderError| CliError::BadInput(format!("{e}; check --noise, --blur, --k1"));
    let out = std::path::Path::new(&args.out);
    let written = if args.rgb {
        let img = r.render_rgb(&scene, &opts).map_err(bad)?;
        write_atomically(out, |tmp| img.save(tmp))
    } else {
        let img = r.render_gray(&scene, &opts).map_err(bad)?;
        write_atomically(out, |tmp| img.save(tmp))
    };
    written.map_err(|e| CliError::BadInput(format!("{e}; check --out")))?;
    let cam = &scene.camera_T_world;
    let k = &scene.intrinsics;
    let marks = scene
        .disks
        .iter()
        .map(|disk| {
            disk_image_centre(k, &(cam * disk.centre), &(cam.rotation * disk.normal), disk.radius)
                .map(|p| [p.x, p.y])
        })
        .collect();
    print_json(&Output { out: &args.out, width: k.width, height: k.height, marks })
}
