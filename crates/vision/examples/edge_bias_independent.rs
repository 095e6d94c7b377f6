//! The final fit's edge points at the true camera on scenes of the independent generator
//! (`bench/imagegen/scenes.py`; docs/localization.md, "Bias of the edge points"): per directory, over the
//! visible model edges with at least 5 edge points, the RMS of the edges' mean signed offsets from their true
//! images (the per-edge bias: what the camera fit cannot average out) and the RMS of the points about their
//! edge's mean (the noise), silhouettes and creases apart, for the parabola and the centroid estimators.
//! Scenes with lens distortion are left out (the true camera is pinhole on the undistorted image only).
//!
//! `cargo run --release -p servograsp-vision --example edge_bias_independent -- DIR [DIR ...]`

#[path = "../tests/support/independent.rs"]
#[allow(missing_docs)]
mod independent;

use vision::camfit::PinholeView;
use vision::edgefit::{EdgeSearch, SubPixel, edge_points};
use vision::segments::{GrayView, SegmentDetector};
use vision::wireframe::{object_px, project_wireframe};

/// Sums of squares: (edges' means², edges, points about their mean², points).
#[derive(Default, Clone, Copy)]
struct Acc(f64, usize, f64, usize);

impl Acc {
    fn row(&self) -> String {
        let r =
            |s: f64, n: usize| if n == 0 { "-".to_string() } else { format!("{:.3}", (s / n as f64).sqrt()) };
        format!("{} ({} edges) | {}", r(self.0, self.1), self.1, r(self.2, self.3))
    }
}

fn main() {
    println!("| set | estimator | silhouettes: bias RMS px | noise px | creases: bias RMS px | noise px |");
    println!("|---|---|---|---|---|---|");
    for dir in std::env::args().skip(1) {
        let scenes = independent::load_dir(std::path::Path::new(&dir));
        for (name, est) in [("parabola", SubPixel::Parabola), ("centroid", SubPixel::Centroid)] {
            let mut acc = [Acc::default(); 2];
            for s in scenes.iter().filter(|s| !s.k_true.is_distorted()) {
                measure(s, est, &mut acc);
            }
            let set =
                std::path::Path::new(&dir).file_name().map_or(dir.clone(), |f| f.to_string_lossy().into());
            println!("| {set} | {name} | {} | {} |", acc[0].row(), acc[1].row());
        }
    }
}

fn measure(s: &independent::Scene, est: SubPixel, acc: &mut [Acc; 2]) {
    let Ok(view) = GrayView::new(s.image.width(), s.image.height(), s.image.data()) else { return };
    let k = s.k_true;
    let rt = k.matrix().try_inverse().expect("K") * s.camera_matrix;
    let r = nalgebra::Rotation3::from_matrix(&rt.fixed_view::<3, 3>(0, 0).into_owned());
    let pose = geometry::se3::pose_from_parts(r.matrix(), &rt.column(3).into_owned());
    let truth = PinholeView { intrinsics: k, camera_T_object: pose };
    let Ok(wire) = project_wireframe(&s.model, &k, &pose, 8.0) else { return };
    let mut det = SegmentDetector::new(vision::locate::LocateParams::default().segments).expect("detector");
    det.detect(&view);
    let search = EdgeSearch {
        step_px: (object_px(&wire) / 150.0).max(1.0),
        search_px: 2.0,
        end_px: 3.0,
        threshold: det.last_threshold(),
        skip_ambiguous: true,
        estimator: est,
        min_edge_contrast: 0.0,
    };
    let v = s.model.vertices();
    let pts = edge_points(&s.model, &wire, &view, &search);
    let centre = wire
        .vertices
        .iter()
        .fold(geometry::Point2::origin(), |c, x| c + x.position.coords / wire.vertices.len() as f64);
    let verbose = std::env::var("EDGE_BIAS_SCENES").is_ok() && est == SubPixel::Parabola;
    let (mut outward, mut n_out) = (0.0, 0);
    let (mut ata, mut atb) = (nalgebra::Matrix2::<f64>::zeros(), nalgebra::Vector2::<f64>::zeros());
    for e in &wire.edges {
        let d: Vec<f64> = pts
            .iter()
            .filter(|l| l.a == v[e.a] && l.b == v[e.b])
            .filter_map(|l| truth.line_distances(l).map(|d| d[0]))
            .filter(|d| d.abs() < 1.5)
            .collect();
        if d.len() < 5 {
            continue;
        }
        let m = d.iter().sum::<f64>() / d.len() as f64;
        let (Some(pa), Some(pb)) = (truth.project(&v[e.a]), truth.project(&v[e.b])) else { continue };
        let t = (pb - pa).normalize();
        let n = nalgebra::Vector2::new(-t.y, t.x);
        ata += n * n.transpose();
        atb += n * m;
        if e.silhouette {
            outward += if n.dot(&(pa - centre)) >= 0.0 { m } else { -m };
            n_out += 1;
        }
        let a = &mut acc[usize::from(!e.silhouette)];
        a.0 += m * m;
        a.1 += 1;
        a.2 += d.iter().map(|x| (x - m).powi(2)).sum::<f64>();
        a.3 += d.len();
    }
    if verbose {
        let shift = ata.try_inverse().map(|i| i * atb).unwrap_or_default();
        println!(
            "  {}: silhouettes' mean outward offset {:+.3} px ({n_out}), best translation ({:+.3}, {:+.3}) px",
            s.name,
            outward / n_out.max(1) as f64,
            shift.x,
            shift.y
        );
    }
}
