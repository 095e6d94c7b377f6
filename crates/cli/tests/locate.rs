//! `servograsp locate` on a rendered scene (the vision crate's test scenes), and its failures.

#[path = "../../vision/tests/support/scene.rs"]
#[allow(missing_docs)]
mod scene;

use geometry::polyhedron::Polyhedron;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servograsp")).args(args).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servograsp-locate-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Writes a grasp file `name`: `object_T_gripper` a translation by `z` m along the object's z, and 4 marks.
fn grasp_file(name: &str, z: f64) -> PathBuf {
    let grasp = tmp(name);
    let text = format!(
        r#"{{"object_T_gripper": [[1,0,0,0],[0,1,0,0],[0,0,1,{z}],[0,0,0,1]],
            "gripper_points": [[0.02,0,0],[-0.02,0,0],[0,0.02,0.01],[0,-0.02,0.02]]}}"#
    );
    std::fs::write(&grasp, text).unwrap();
    grasp
}

fn s(x: &Path) -> String {
    x.to_str().unwrap().to_string()
}

/// Runs `locate` on `image` with `model` and `guess`, then the further `args`.
fn locate(image: &Path, model: &Path, guess: &Path, args: &[&str]) -> Output {
    let (i, m, g) = (s(image), s(model), s(guess));
    let mut all = vec!["locate", "--image", &i, "--model", &m, "--camera-guess", &g];
    all.extend_from_slice(args);
    bin(&all)
}

/// Every vertex match of `locate`'s output `v` is within 1.5 px of the true projection of its vertex
/// (independent: the scene's own pose and focal length).
fn assert_matches_on_the_truth(v: &serde_json::Value, sc: &scene::Scene, model: &Polyhedron) {
    let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
    let t = nalgebra::Vector3::new(sc.translation[0], sc.translation[1], sc.translation[2]);
    for m in v["matches"].as_array().unwrap() {
        let i = m[0].as_u64().unwrap() as usize;
        let q = r * model.vertices()[i].coords + t;
        let (u, w) = (scene::F * q.x / q.z + 319.5, scene::F * q.y / q.z + 239.5);
        let (mu, mv) = (m[1][0].as_f64().unwrap(), m[1][1].as_f64().unwrap());
        assert!((mu - u).hypot(mv - w) < 1.5, "vertex {i}: ({mu}, {mv}) vs ({u}, {w})");
    }
}

/// Writes the scene image, the model and a guess (focal +10%, pose off by ~10 deg / 5 cm); returns the truth.
fn setup(seed: u64) -> (Vec<PathBuf>, scene::Scene, Polyhedron) {
    setup_model("house", seed)
}

fn setup_model(name: &str, seed: u64) -> (Vec<PathBuf>, scene::Scene, Polyhedron) {
    // Files of their own for each call: the tests run in parallel, several on the same scene.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let tag = format!("{name}-{seed}-{}", CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
    let model = Polyhedron::builtin(name).unwrap();
    let c = model.centre_of_mass();
    let vs: Vec<[f64; 3]> = model.vertices().iter().map(|p| [p.x - c.x, p.y - c.y, p.z - c.z]).collect();
    let centred = Polyhedron::new(
        vs.iter().map(|p| geometry::Point3::new(p[0], p[1], p[2])).collect(),
        model.faces().to_vec(),
    )
    .unwrap();
    let solid = scene::Solid { vertices: vs, faces: model.faces().to_vec(), convex: model.is_convex() };
    let sc = scene::render(&solid, seed, scene::SceneOptions { noise_sigma: 3.0, clutter: 12 });
    let img = vision::GrayImage::from_vec(scene::W, scene::H, sc.pixels.clone()).unwrap();
    let ip = tmp(&format!("scene-{tag}.png"));
    img.save(&ip).unwrap();
    let mp = tmp(&format!("{tag}.json"));
    std::fs::write(&mp, centred.to_json_string()).unwrap();
    let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
    let dr = nalgebra::Rotation3::from_euler_angles(0.1, -0.12, 0.08).into_inner();
    let t = [sc.translation[0] + 0.03, sc.translation[1] - 0.03, sc.translation[2] + 0.03];
    let g = dr * r;
    let rows: Vec<[f64; 4]> = (0..3)
        .map(|i| [g[(i, 0)], g[(i, 1)], g[(i, 2)], t[i]])
        .chain(std::iter::once([0.0, 0.0, 0.0, 1.0]))
        .collect();
    let guess = serde_json::json!({
        "intrinsics": {"fx": scene::F * 1.1, "fy": scene::F * 1.1, "cx": 319.5, "cy": 239.5},
        "camera_T_object": rows,
    });
    let gp = tmp(&format!("guess-{tag}.json"));
    std::fs::write(&gp, guess.to_string()).unwrap();
    (vec![ip, mp, gp], sc, centred)
}

#[test]
fn locates_the_house_and_prints_matches_m_and_the_goal_image() {
    let (p, sc, model) = setup(31);
    let grasp = grasp_file("grasp.json", 0.02);
    let overlay = tmp("overlay.png");
    let o = locate(&p[0], &p[1], &p[2], &["--grasp", &s(&grasp), "--overlay", &s(&overlay)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["matches"].as_array().unwrap().len() >= 6);
    assert_matches_on_the_truth(&v, &sc, &model);
    assert!(v["inlier_rms_px"].as_f64().unwrap() < 1.0);
    assert_eq!(v["camera_matrix"].as_array().unwrap().len(), 3);
    assert_eq!(v["goal_image_points"].as_array().unwrap().len(), 4);
    let ov = vision::GrayImage::open(&overlay).unwrap();
    assert_eq!((ov.width(), ov.height()), (scene::W, scene::H));
}

#[test]
fn locates_the_wedge_from_five_vertices_and_its_edges_with_the_true_goal_image() {
    // The wedge often shows only 5 of its 6 vertices: the camera comes from vertex and line matches.
    let (p, sc, model) = setup_model("wedge", 41);
    let grasp = grasp_file("grasp-wedge.json", 0.03);
    let o = locate(&p[0], &p[1], &p[2], &["--grasp", &s(&grasp)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = nalgebra::Matrix3::from_fn(|i, j| sc.rotation[i][j]);
    let t = nalgebra::Vector3::new(sc.translation[0], sc.translation[1], sc.translation[2]);
    let proj = |x: nalgebra::Vector3<f64>| {
        let q = r * x + t;
        (scene::F * q.x / q.z + 319.5, scene::F * q.y / q.z + 239.5)
    };
    let matches = v["matches"].as_array().unwrap();
    let lines = v["line_matches"].as_array().unwrap();
    assert!(matches.len() >= 4 && matches.len() + lines.len() >= 6, "{v}");
    for m in matches {
        let (u, w) = proj(model.vertices()[m[0].as_u64().unwrap() as usize].coords);
        assert!((m[1][0].as_f64().unwrap() - u).hypot(m[1][1].as_f64().unwrap() - w) < 1.5);
    }
    // Goal image against the true projection of the marks (centred model: object_T_gripper acts on it).
    let marks = [[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0], [0.0, 0.02, 0.01], [0.0, -0.02, 0.02]];
    let goal = v["goal_image_points"].as_array().unwrap();
    assert_eq!(goal.len(), 4);
    for (g, b) in goal.iter().zip(marks) {
        let (u, w) = proj(nalgebra::Vector3::new(b[0], b[1], b[2] + 0.03));
        let e = (g[0].as_f64().unwrap() - u).hypot(g[1].as_f64().unwrap() - w);
        assert!(e < 1.0, "goal error {e} px");
    }
}

#[test]
fn an_image_without_the_object_exits_3_saying_why() {
    let (p, _, _) = setup(32);
    let blank = tmp("blank.png");
    vision::GrayImage::filled(scene::W, scene::H, 40).save(&blank).unwrap();
    let o = locate(&blank, &p[1], &p[2], &[]);
    assert_eq!(o.status.code(), Some(3));
    assert!(o.stdout.is_empty());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("localization failed"), "{err}");
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    let (p, _, _) = setup(33);
    let typo = tmp("typo.json");
    std::fs::write(&typo, r#"{"intrinsics": {"fx": 1, "fy": 1, "cx": 0, "cy": 0}, "camera_T_objekt": []}"#)
        .unwrap();
    let bad_model = tmp("bad.json");
    std::fs::write(&bad_model, r#"{"vertices": [[0,0,0]], "faces": []}"#).unwrap();
    for (image, model, guess) in [
        (Path::new("/nonexistent.png"), p[1].as_path(), p[2].as_path()),
        (&p[0], &bad_model, &p[2]),
        (&p[0], &p[1], &typo),
    ] {
        let o = locate(image, model, guess, &[]);
        assert_eq!(o.status.code(), Some(2), "{image:?} {model:?} {guess:?}");
        assert!(o.stdout.is_empty());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}

#[test]
fn a_guess_with_lens_distortion_goes_through_the_undistorted_image_and_a_bad_key_is_bad_input() {
    let (p, sc, model) = setup(31);
    let mut guess: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p[2]).unwrap()).unwrap();
    // A lens this close to a pinhole moves no pixel by more than 0.01 px: the matches stay on the truth.
    guess["intrinsics"]["distortion"] = serde_json::json!({"k1": 1e-4, "p2": 1e-6});
    let gp = tmp("guess-distorted.json");
    std::fs::write(&gp, guess.to_string()).unwrap();
    let o = locate(&p[0], &p[1], &gp, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_matches_on_the_truth(&v, &sc, &model);
    guess["intrinsics"]["distortion"] = serde_json::json!({"k9": 0.1});
    std::fs::write(&gp, guess.to_string()).unwrap();
    let o = locate(&p[0], &p[1], &gp, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("k9"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Writes the seed inputs of the whole-binary fuzzing of `locate` (`bench/fuzz_cli.py`): the house scene of
/// the test above, its model and its guess. Run with `cargo test -p servograsp --test locate -- --ignored`.
#[test]
#[ignore]
fn write_fuzz_seeds() {
    let (p, _, _) = setup(31);
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/fuzz_seeds");
    std::fs::create_dir_all(&dir).unwrap();
    let img = vision::GrayImage::open(&p[0]).unwrap();
    img.save(dir.join("house.jpg")).unwrap();
    std::fs::copy(&p[1], dir.join("house.json")).unwrap();
    std::fs::copy(&p[2], dir.join("house.guess.json")).unwrap();
}
