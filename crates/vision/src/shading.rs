//! Edges the image cannot show: a predicted crease between two faces of one gray (two roof faces lit alike)
//! has no image edge to find, whatever the pose.
//!
//! An edge part is **unseen** when (all of):
//! - it is a crease: a face of the model's edge on either side of it;
//! - it is not supported: fewer than [`SUPPORTED_FRACTION`] of its samples (one per pixel, at most
//!   [`crate::evidence::MAX_SAMPLES_PER_EDGE`], [`END_PX`] left out at both ends) have a derivative across it
//!   of at least the edge threshold within 1 px;
//! - the gray either side ([`SIDE_PX`] off the edge, mean over the samples) differs by less than
//!   [`SAME_GRAY`] thresholds;
//! - each face of the model on either side of it is **seen** with that gray: another edge part of that face is
//!   supported and its gray on the face's side is within [`SAME_GRAY`] thresholds of this one's.
//!
//! The last condition keeps the rule from excusing a wrong model: a face that no supported edge shows is no
//! excuse for its invisible edges. Silhouettes are never unseen: a face with the table's gray against the
//! table is indistinguishable from a wrong model's face over the table (in the renderer's scenes of other
//! objects a house was then found in 9 of 200 box and L-block scenes), and the matcher excuses creases only
//! for a hypothesis with no sign of incompleteness (no continued extension, no segment leaving it). Unseen edge parts are neither evidence for nor against the hypothesis
//! (they are left out of the edge evidence and the gradient support).

use crate::edgefit::{bilinear, derivative};
use crate::segments::GrayView;
use crate::wireframe::{FaceImages, WireframeView, edge_sides};

/// Distance either side of an edge at which the grays are read, pixels.
pub const SIDE_PX: f64 = 2.5;
/// Left out at both ends of an edge part, pixels.
pub const END_PX: f64 = 2.5;
/// Largest gray difference of one gray, in edge thresholds.
pub const SAME_GRAY: f64 = 1.5;
/// Least fraction of supported samples of a supported edge part.
pub const SUPPORTED_FRACTION: f64 = 0.75;

/// What one edge part's samples show: the mean grays on its normal's side and on the other, and the
/// fraction of samples with an image edge within 1 px. None when no sample can be read.
pub(crate) fn edge_stats(
    e: &crate::wireframe::ProjectedEdge,
    img: &GrayView<'_>,
    threshold: f64,
) -> Option<([f64; 2], f64)> {
    // Sampled along the whole part this one was clipped from; only the samples whose side reads can lie in
    // the image are visited.
    let l = e.lattice();
    let len = l.length_px;
    let usable = len - 2.0 * END_PX;
    if usable < 1.0 {
        return None;
    }
    let d = l.dir;
    let n = nalgebra::Vector2::new(-d.y, d.x);
    let count = (usable.floor() as usize + 1).min(crate::evidence::MAX_SAMPLES_PER_EDGE);
    let (mut sides, mut on, mut read) = ([0.0, 0.0], 0usize, 0usize);
    let x = |i: usize| END_PX + usable * (i as f64 + 0.5) / count as f64;
    let within = Some(crate::wireframe::image_box((img.width() as u32, img.height() as u32), SIDE_PX + 2.0));
    for i in l.indices(count, x, within) {
        let q = l.at(x(i));
        let (Some(a), Some(b)) = (bilinear(img, q + n * SIDE_PX), bilinear(img, q - n * SIDE_PX)) else {
            continue;
        };
        let edge = [-1.0, 0.0, 1.0]
            .iter()
            .any(|&s| derivative(img, q + n * s, n, d).is_some_and(|g| g.abs() >= threshold));
        sides[0] += a;
        sides[1] += b;
        on += edge as usize;
        read += 1;
    }
    (read > 0).then(|| ([sides[0] / read as f64, sides[1] / read as f64], on as f64 / read as f64))
}

/// `view` (the model seen as `faces` says) without its unseen edge parts (module documentation) in `img`,
/// whose edges reach `threshold` (gray levels per pixel).
pub fn without_unseen_edges(
    faces: &FaceImages,
    view: &WireframeView,
    img: &GrayView<'_>,
    threshold: f64,
) -> WireframeView {
    let sides = edge_sides(faces, view);
    let stats: Vec<Option<([f64; 2], f64)>> =
        view.edges.iter().map(|e| edge_stats(e, img, threshold)).collect();
    let same = SAME_GRAY * threshold;
    // The grays each face is seen with: on its side of its supported edge parts.
    let mut seen: Vec<(usize, f64)> = Vec::new();
    for (s, f) in stats.iter().zip(&sides) {
        if let Some((g, support)) = s
            && *support >= SUPPORTED_FRACTION
        {
            seen.extend((0..2).filter_map(|k| f[k].map(|face| (face, g[k]))));
        }
    }
    let unseen = |i: usize| -> bool {
        let Some((g, support)) = stats[i] else { return false };
        let faces = sides[i];
        support < SUPPORTED_FRACTION
            && (g[0] - g[1]).abs() < same
            && faces.iter().all(|f| f.is_some())
            && (0..2).all(|k| {
                faces[k]
                    .is_none_or(|face| seen.iter().any(|&(f, gray)| f == face && (gray - g[k]).abs() < same))
            })
    };
    let edges = view.edges.iter().enumerate().filter(|(i, _)| !unseen(*i)).map(|(_, e)| *e).collect();
    WireframeView { edges, vertices: view.vertices.clone(), outside: view.outside.clone() }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camfit::PinholeView;
    use crate::wireframe::project_wireframe;
    use geometry::Pose;
    use geometry::camera::Intrinsics;
    use geometry::polyhedron::Polyhedron;

    pub(crate) const W: usize = 240;
    pub(crate) const H: usize = 200;

    /// The cube seen in general view, each pixel the gray of the nearest front face whose image holds it
    /// (`grays[face]`), `background` elsewhere.
    pub(crate) fn draw(model: &Polyhedron, cam: &PinholeView, grays: &[u8], background: u8) -> Vec<u8> {
        let v: Vec<geometry::Point3> = model.vertices().iter().map(|p| cam.camera_T_object * p).collect();
        let mut out = vec![background; W * H];
        for (f, face) in model.faces().iter().enumerate() {
            let n = cam.camera_T_object.rotation * model.face_normal(f);
            if n.dot(&v[face[0]].coords) >= 0.0 {
                continue;
            }
            let poly: Vec<[f64; 2]> = face
                .iter()
                .map(|&i| {
                    let q = cam.intrinsics.project(&v[i]).unwrap();
                    [q.x, q.y]
                })
                .collect();
            // A convex solid: front faces do not overlap.
            for (i, px) in out.iter_mut().enumerate() {
                if geometry::polyhedron::point_in_polygon_2d([(i % W) as f64, (i / W) as f64], &poly) {
                    *px = grays[f];
                }
            }
        }
        out
    }

    #[test]
    fn a_crease_between_two_faces_of_one_gray_is_unseen_and_nothing_else() {
        let model = Polyhedron::builtin("box").unwrap();
        let r = nalgebra::UnitQuaternion::from_euler_angles(2.5, 0.5, 0.4);
        let cam = PinholeView {
            intrinsics: Intrinsics::centred(300.0, W as u32, H as u32),
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.45), r),
        };
        let view = project_wireframe(&model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let front: Vec<usize> = (0..model.faces().len())
            .filter(|&f| {
                let n = cam.camera_T_object.rotation * model.face_normal(f);
                n.dot(&(cam.camera_T_object * model.vertices()[model.faces()[f][0]]).coords) < 0.0
            })
            .collect();
        assert_eq!(front.len(), 3, "a general view of a box shows three faces");
        // Two front faces of gray 150, the third 210, the table 40.
        let mut grays = vec![0u8; model.faces().len()];
        grays[front[0]] = 150;
        grays[front[1]] = 150;
        grays[front[2]] = 210;
        let img = draw(&model, &cam, &grays, 40);
        let g = GrayView::new(W, H, &img).unwrap();
        let faces = FaceImages::new(&model, &cam.intrinsics, &cam.camera_T_object);
        let kept = without_unseen_edges(&faces, &view, &g, 5.0);
        let sides = edge_sides(&faces, &view);
        let between = |s: &[Option<usize>; 2], a: usize, b: usize| {
            s.contains(&Some(front[a])) && s.contains(&Some(front[b]))
        };
        let expected: Vec<_> =
            view.edges.iter().zip(&sides).filter(|(_, s)| !between(s, 0, 1)).map(|(e, _)| *e).collect();
        assert_eq!(view.edges.len(), 9);
        assert_eq!(kept.edges, expected);
        assert_eq!(kept.edges.len(), 8);
        // The third face with the table's gray: its silhouettes are never unseen (the crease of one gray
        // still is).
        grays[front[2]] = 40;
        let img = draw(&model, &cam, &grays, 40);
        let g = GrayView::new(W, H, &img).unwrap();
        let kept = without_unseen_edges(&faces, &view, &g, 5.0);
        assert_eq!(kept.edges.len(), 8);
    }
}
