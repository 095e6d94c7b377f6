//! The camera's first and last views of a run (the paper's Figure 3, bottom): the scene rendered by
//! `sim::render` (table, object, gripper with its marks) with the goal marks of both phases, the tracked
//! marks and their image paths drawn over it.

use crate::ReportError;
use crate::font::FAMILY;
use geometry::Pose;
use plotters::prelude::*;
use sim::render::{RenderOptions, Renderer};
use sim::simulate::{Outcome, World};
use sim::view::scene;
use std::path::Path;

/// Colours of the four marks' paths.
const MARK_COLORS: [RGBColor; 4] =
    [RGBColor(255, 80, 80), RGBColor(80, 220, 80), RGBColor(90, 160, 255), RGBColor(255, 200, 40)];

/// Renders the view at `base_T_gripper` and overlays the goal marks, the marks' image paths up to row
/// `upto` of the trace and the marks at that row; an RGB buffer (`width × height × 3`).
fn overlay_view(
    world: &World,
    outcome: &Outcome,
    base_T_gripper: &Pose,
    marks_now: &[[f64; 2]; 4],
    upto: usize,
    title: &str,
) -> Result<(Vec<u8>, u32, u32), ReportError> {
    let mut renderer = Renderer::new();
    let img = renderer
        .render_rgb(&scene(world, base_T_gripper), &RenderOptions::default())
        .map_err(|e| ReportError::draw(title, e))?;
    let (w, h) = (img.width() as u32, img.height() as u32);
    let mut buf = img.data().to_vec();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |x: &dyn std::fmt::Display| ReportError::draw(title, x);
        // Pixel (u, v) has its centre at (u, v) (section 0), the backend's pixel (u, v) too.
        let px = |p: &[f64; 2]| (p[0].round() as i32, p[1].round() as i32);
        let tr = &outcome.trace[..upto.min(outcome.trace.len())];
        for j in 0..4 {
            let pts: Vec<(i32, i32)> = tr
                .iter()
                .map(|r| r.s_true[j])
                .filter(|p| p[0].is_finite() && p[1].is_finite())
                .map(|p| px(&p))
                .collect();
            if pts.len() > 1 {
                root.draw(&PathElement::new(pts, MARK_COLORS[j].stroke_width(2))).map_err(|x| e(&x))?;
            }
        }
        // Goals: the pre-grasp's (phase 1) as crosses, the grasp's (phase 2) as squares.
        let mut goals: Vec<(u8, [[f64; 2]; 4])> = Vec::new();
        for r in &outcome.trace {
            if !goals.iter().any(|g| g.0 == r.phase) {
                goals.push((r.phase, r.s_goal));
            }
        }
        for (phase, g) in &goals {
            for (j, p) in g.iter().enumerate() {
                let c = px(p);
                let col = MARK_COLORS[j];
                if *phase == 1 {
                    root.draw(&Cross::new(c, 7, col.stroke_width(2))).map_err(|x| e(&x))?;
                } else {
                    root.draw(&Rectangle::new([(c.0 - 6, c.1 - 6), (c.0 + 6, c.1 + 6)], col.stroke_width(2)))
                        .map_err(|x| e(&x))?;
                }
            }
        }
        for (j, p) in marks_now.iter().enumerate() {
            if p[0].is_finite() && p[1].is_finite() {
                root.draw(&Circle::new(px(p), 9, MARK_COLORS[j].stroke_width(2))).map_err(|x| e(&x))?;
            }
        }
        let style = (FAMILY, 16).into_font().color(&WHITE);
        root.draw(&Text::new(title.to_string(), (8, 6), style.clone())).map_err(|x| e(&x))?;
        root.draw(&Text::new(
            "circles: marks   lines: image paths   x: pre-grasp goal   squares: grasp goal".to_string(),
            (8, h as i32 - 22),
            style,
        ))
        .map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
    }
    Ok((buf, w, h))
}

fn save_png(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), ReportError> {
    image::save_buffer(path, buf, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| ReportError::write(path, e))
}

/// Writes `view_first.png` and `view_last.png` into `dir`; returns the file names.
/// The scene is the outcome's world, at the run's start and last joint angles.
pub fn write_views(dir: &Path, outcome: &Outcome) -> Result<Vec<String>, ReportError> {
    crate::font::ensure()?;
    let world = &outcome.world;
    let start = world.true_arm.forward(&outcome.start_joints);
    let s0 = world.true_image(&start).map_or([[f64::NAN; 2]; 4], |s| s.map(|p| [p.x, p.y]));
    let (buf, w, h) = overlay_view(world, outcome, &start, &s0, 0, "first view")?;
    save_png(&dir.join("view_first.png"), &buf, w, h)?;
    let (last_pose, last_marks) = match outcome.trace.last() {
        Some(r) => (world.true_arm.forward(&r.joints), r.s_true),
        None => (start, s0),
    };
    let title =
        format!("last view ({} iterations, {})", outcome.report.iterations, outcome.report.stop_reason);
    let (buf, w, h) = overlay_view(world, outcome, &last_pose, &last_marks, outcome.trace.len(), &title)?;
    save_png(&dir.join("view_last.png"), &buf, w, h)?;
    let mut files = vec!["view_first.png".to_string(), "view_last.png".to_string()];
    if let Some(name) = write_localization(dir, outcome)? {
        files.push(name);
    }
    Ok(files)
}

/// Writes `localization.png` (the paper's Figure 3: segments, junctions and the matched model over the
/// frame the object was localized in) when the run localized its object; returns the file name.
pub fn write_localization(dir: &Path, outcome: &Outcome) -> Result<Option<String>, ReportError> {
    let Some(l) = &outcome.localization else { return Ok(None) };
    let view = vision::segments::GrayView::new(l.image.width(), l.image.height(), l.image.data())
        .map_err(|e| ReportError::draw("localization overlay", e))?;
    let rgb = vision::locate::overlay(&view, &l.located)
        .map_err(|e| ReportError::draw("localization overlay", e))?;
    let path = dir.join("localization.png");
    rgb.save(&path).map_err(|e| ReportError::write(&path, e))?;
    Ok(Some("localization.png".into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::scenario::Scenario;

    #[test]
    fn the_rendered_marks_sit_inside_the_drawn_circles() {
        let sc = Scenario::default();
        let outcome = sim::simulate::run(&sc, None).unwrap();
        let world = &outcome.world;
        let start = world.true_arm.forward(&outcome.start_joints);
        let s0 = world.true_image(&start).unwrap().map(|p| [p.x, p.y]);
        let (buf, w, _) = overlay_view(world, &outcome, &start, &s0, 0, "t").unwrap();
        let at = |u: i32, v: i32| {
            let i = 3 * (v as usize * w as usize + u as usize);
            [buf[i], buf[i + 1], buf[i + 2]]
        };
        for (j, p) in s0.iter().enumerate() {
            let (u, v) = (p[0].round() as i32, p[1].round() as i32);
            // The renderer's white disk at the projected mark ...
            let c = at(u, v);
            assert!(c.iter().all(|&x| x > 150), "mark {j} at ({u}, {v}): {c:?}");
            // ... and the overlay's ring of radius 9 px around it, in the mark's colour.
            let ring = [at(u + 9, v), at(u - 9, v), at(u, v + 9), at(u, v - 9)];
            let col = MARK_COLORS[j];
            let hits = ring.iter().filter(|c| **c == [col.0, col.1, col.2]).count();
            assert!(hits >= 3, "mark {j}: ring {ring:?}");
        }
    }
}
