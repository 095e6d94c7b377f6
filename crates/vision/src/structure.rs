//! What a localization's image evidence shows beyond an outline: a quadrilateral is fitted by every model.
//!
//! The camera is fitted with 7 degrees of freedom (pose and one focal scale). An image line gives two
//! constraints, whatever the number of model edges on it. Four lines, a quadrilateral, give 8: one more than
//! the camera has parameters, so every model whose view can show a four-sided outline is fitted to any image
//! quadrilateral by the camera alone (a house to a box's top face, an L block to a wedge's sloped face seen as
//! a rectangle, a wedge to a U block's end), its other edges laid across one uniform face or onto the
//! outline's own lines. Such a localization is refused unless the image shows some of the model's inside as
//! well: a **crease** (an edge part between two front faces) on an image edge of its own.
//!
//! So a localization is accepted when (either):
//! - at least one crease is **seen**: supported, and on no image line of a supported silhouette part;
//! - its supported silhouette parts lie on at least `min_outline_lines` distinct image lines.
//!
//! An edge part is **supported** when it is long enough for [`crate::evidence::MIN_WEAK_SAMPLES`] samples
//! (one per pixel, [`crate::shading::END_PX`] left out at both ends) and at least
//! [`crate::shading::SUPPORTED_FRACTION`] of them have a derivative across it of at least the edge threshold
//! within 1 px (the measure of [`crate::shading`]). Silhouette parts the model itself predicts to show no
//! contrast ([`crate::wireframe::without_like_faced_silhouettes`]) are left out: no evidence either way.
//! Supported parts lie on **one image line** when the two ends farthest apart of the two parts carry a line
//! within `line_px` of the other two ends (the matcher's tolerance: `MatchParams::match_tol_px`); a short
//! part's own direction is not trusted beyond its length.

use crate::camfit::PinholeView;
use crate::segments::GrayView;
use crate::wireframe::{FaceImages, ProjectedEdge, WireframeView, without_like_faced_silhouettes};
use geometry::polyhedron::Polyhedron;
use geometry::union_find::UnionFind;
use thiserror::Error;

/// Tuning of [`Structure::check`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StructureParams {
    /// Fewest distinct image lines of the supported silhouette of a localization that shows none of its
    /// creases (0: not tested).
    pub min_outline_lines: usize,
    /// Largest distance of an end point from the line of two parts on one image line, pixels.
    pub line_px: f64,
}

impl Default for StructureParams {
    fn default() -> Self {
        Self { min_outline_lines: 5, line_px: 1.0 }
    }
}

/// A localization whose image evidence is an outline of too few lines and nothing inside ([`Structure::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Error)]
#[error(
    "its image evidence is an outline of {lines} lines and none of its creases (at least {need} lines or a \
     crease needed: a quadrilateral fits any model with a four-sided view)"
)]
pub struct OutlineOnly {
    /// Distinct image lines of the supported silhouette.
    pub lines: usize,
    /// [`StructureParams::min_outline_lines`].
    pub need: usize,
}

/// What the supported edge parts of a view show ([`structure`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Structure {
    /// Distinct image lines holding a supported silhouette part.
    pub outline_lines: usize,
    /// Supported creases on no image line of a supported silhouette part.
    pub creases_seen: usize,
}

/// Whether the edge part `e` is supported in `img` (module documentation).
fn supported(e: &ProjectedEdge, img: &GrayView<'_>, threshold: f64) -> bool {
    let least = 2.0 * crate::shading::END_PX + crate::evidence::MIN_WEAK_SAMPLES as f64;
    e.lattice().length_px >= least
        && crate::shading::edge_stats(e, img, threshold)
            .is_some_and(|(_, support)| support >= crate::shading::SUPPORTED_FRACTION)
}

/// Whether the parts `a` and `b` lie on one image line within `tol` (module documentation).
pub fn one_line(a: &ProjectedEdge, b: &ProjectedEdge, tol: f64) -> bool {
    let ends = [a.p0, a.p1, b.p0, b.p1];
    let (mut far, mut pair) = (-1.0, (0, 1));
    for i in 0..4 {
        for j in i + 1..4 {
            let d = (ends[i] - ends[j]).norm();
            if d > far {
                (far, pair) = (d, (i, j));
            }
        }
    }
    let (p, q) = (ends[pair.0], ends[pair.1]);
    (0..4).filter(|&k| k != pair.0 && k != pair.1).all(|k| {
        let d = q - p;
        let len = d.norm();
        len > 1e-9 && (d.x * (ends[k].y - p.y) - d.y * (ends[k].x - p.x)).abs() / len <= tol
    })
}

/// What the supported parts of `edges` show in `img`, whose edges reach `threshold` (gray levels per pixel):
/// the distinct lines of the supported silhouette and the creases seen (module documentation).
pub fn structure(edges: &[ProjectedEdge], img: &GrayView<'_>, threshold: f64, line_px: f64) -> Structure {
    let on: Vec<&ProjectedEdge> = edges.iter().filter(|e| supported(e, img, threshold)).collect();
    let mut sets = UnionFind::new(on.len());
    for i in 0..on.len() {
        for j in i + 1..on.len() {
            if one_line(on[i], on[j], line_px) {
                sets.union(i, j);
            }
        }
    }
    let (_, lines) = sets.sets();
    let outline = |l: &Vec<usize>| l.iter().any(|&i| on[i].silhouette);
    Structure {
        outline_lines: lines.iter().filter(|l| outline(l)).count(),
        creases_seen: lines.iter().filter(|l| !outline(l)).map(|l| l.len()).sum(),
    }
}

/// What the supported edge parts of `model` seen through `cam` (its visible wire frame `view`) show in `img`,
/// the like-faced silhouettes left out ([`structure`]).
pub fn structure_of(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    img: &GrayView<'_>,
    threshold: f64,
    p: &StructureParams,
) -> Structure {
    let faces = FaceImages::new(model, &cam.intrinsics, &cam.camera_T_object);
    let shown = without_like_faced_silhouettes(&faces, view);
    structure(&shown.edges, img, threshold, p.line_px)
}

impl Structure {
    /// `Ok` when it shows a crease or an outline of at least [`StructureParams::min_outline_lines`] lines
    /// (module documentation; always with 0), else the outline's figures.
    pub fn check(&self, p: &StructureParams) -> Result<(), OutlineOnly> {
        if p.min_outline_lines == 0 || self.creases_seen > 0 || self.outline_lines >= p.min_outline_lines {
            Ok(())
        } else {
            Err(OutlineOnly { lines: self.outline_lines, need: p.min_outline_lines })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::tests::{H, W, draw};
    use crate::wireframe::project_wireframe;
    use geometry::camera::Intrinsics;
    use geometry::{Point2, Pose};

    fn seen(
        model: &Polyhedron,
        r: nalgebra::UnitQuaternion<f64>,
    ) -> (PinholeView, WireframeView, Vec<usize>) {
        let cam = PinholeView {
            intrinsics: Intrinsics::centred(300.0, W as u32, H as u32),
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.45), r),
        };
        let view = project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let front = (0..model.faces().len())
            .filter(|&f| {
                let n = cam.camera_T_object.rotation * model.face_normal(f);
                n.dot(&(cam.camera_T_object * model.vertices()[model.faces()[f][0]]).coords) < 0.0
            })
            .collect();
        (cam, view, front)
    }

    fn structure_in(model: &Polyhedron, cam: &PinholeView, view: &WireframeView, grays: &[u8]) -> Structure {
        let img = draw(model, cam, grays, 40);
        let g = GrayView::new(W, H, &img).unwrap();
        structure_of(model, cam, view, &g, 5.0, &StructureParams::default())
    }

    #[test]
    fn a_box_in_general_view_shows_a_hexagon_and_its_creases() {
        let model = Polyhedron::builtin("box").unwrap();
        let (cam, view, front) = seen(&model, nalgebra::UnitQuaternion::from_euler_angles(2.5, 0.5, 0.4));
        assert_eq!((front.len(), view.edges.len()), (3, 9), "three faces, nine edges");
        let mut grays = vec![0u8; model.faces().len()];
        for (f, g) in front.iter().zip([150, 100, 210]) {
            grays[*f] = g;
        }
        let s = structure_in(&model, &cam, &view, &grays);
        assert_eq!(s, Structure { outline_lines: 6, creases_seen: 3 });
        // The three faces of one gray: no crease seen, the hexagon alone (six lines) is still accepted.
        for f in &front {
            grays[*f] = 150;
        }
        let s = structure_in(&model, &cam, &view, &grays);
        assert_eq!(s, Structure { outline_lines: 6, creases_seen: 0 });
        assert_eq!(s.check(&StructureParams::default()), Ok(()));
    }

    #[test]
    fn a_quadrilateral_alone_is_refused() {
        // The box seen square to one face from its axis: that face alone is in front, a quadrilateral.
        let model = Polyhedron::builtin("box").unwrap();
        let (cam, view, front) =
            seen(&model, nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3));
        assert_eq!((front.len(), view.edges.len()), (1, 4));
        let mut grays = vec![0u8; model.faces().len()];
        grays[front[0]] = 180;
        let img = draw(&model, &cam, &grays, 40);
        let g = GrayView::new(W, H, &img).unwrap();
        let p = StructureParams::default();
        let s = structure_of(&model, &cam, &view, &g, 5.0, &p);
        assert_eq!(s.check(&p), Err(OutlineOnly { lines: 4, need: 5 }));
        // The same image shows no edge at all to a camera moved 10 px across it: nothing is supported.
        let moved =
            PinholeView { camera_T_object: Pose::translation(0.015, 0.0, 0.0) * cam.camera_T_object, ..cam };
        let far = project_wireframe(&model, &moved.intrinsics, &moved.camera_T_object, 8.0).unwrap();
        assert_eq!(structure_of(&model, &moved, &far, &g, 5.0, &p), Structure::default());
        assert_eq!(s.check(&StructureParams { min_outline_lines: 0, ..p }), Ok(()));
    }

    fn part(a: (f64, f64), b: (f64, f64), silhouette: bool) -> ProjectedEdge {
        let (p0, p1) = (Point2::new(a.0, a.1), Point2::new(b.0, b.1));
        ProjectedEdge { a: 0, b: 1, s0: 0.0, s1: 1.0, p0, p1, silhouette, whole: [p0, p1] }
    }

    #[test]
    fn the_pieces_of_one_line_are_one_line_whatever_their_own_directions() {
        let long = part((0.0, 0.0), (60.0, 0.0), true);
        // A short piece 5 degrees off the long one's direction, both its ends within 0.5 px of its line.
        let short = part((60.0, 0.4), (66.0, -0.12), true);
        assert!(one_line(&long, &short, 1.0) && one_line(&short, &long, 1.0));
        // Parallel 2 px apart, and on one line but bent by 2 px at the joint: two lines.
        assert!(!one_line(&long, &part((0.0, 2.0), (60.0, 2.0), true), 1.0));
        assert!(!one_line(&long, &part((60.0, 0.0), (90.0, 2.0), true), 1.0));
        assert!(one_line(&long, &part((60.0, 0.0), (90.0, 2.0), true), 2.5));
    }
}
