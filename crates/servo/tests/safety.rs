//! The step's limits over random states: every output within the speed limits whatever the state (huge
//! twists included), within the acceleration limits from every state inside the speed limits, and
//! non-finite states refused with a typed error.

use geometry::{Intrinsics, Point2, Pose, Vec3, Vec6, se3};
use nalgebra::{Translation3, UnitQuaternion, Vector2};
use proptest::prelude::*;
use servo::*;
use testkit::servo_frame::default_marks as marks;

fn goal() -> Pose {
    Pose::from_parts(
        Translation3::new(0.01, -0.02, 0.75),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.1, 0.3)),
    )
}

/// A random step: the servo in any mode, the true pose near the goal, a noisy image of it and a state
/// with arbitrary memory (filters, phase, counts) and the given previous twist.
#[derive(Debug, Clone)]
struct Case {
    mode: usize,
    noise: bool,
    /// The true pose's offset from the goal (a twist, scaled in [`setup`]).
    offset: Vec6,
    /// The noise on each mark's pixel.
    pixel_noise: [Vector2<f64>; 4],
    /// The state's filtered error.
    filtered: [Vector2<f64>; 4],
    iteration: u32,
    finish_steps: u32,
    tau: f64,
    switched: bool,
    best_px: f64,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0usize..5,
        any::<bool>(),
        prop::array::uniform6(-1.0..1.0f64),
        prop::array::uniform8(-2.0..2.0f64),
        prop::array::uniform8(-60.0..60.0f64),
        (0u32..3000, 0u32..600, 0.0..1.0f64, any::<bool>(), 0.0..80.0f64),
    )
        .prop_map(
            |(
                mode,
                noise,
                offset,
                pixel_noise,
                filtered,
                (iteration, finish_steps, tau, switched, best_px),
            )| {
                let pairs = |a: [f64; 8]| std::array::from_fn(|j| Vector2::new(a[2 * j], a[2 * j + 1]));
                Case {
                    mode,
                    noise,
                    offset: Vec6::from(offset),
                    pixel_noise: pairs(pixel_noise),
                    filtered: pairs(filtered),
                    iteration,
                    finish_steps,
                    tau,
                    switched,
                    best_px,
                }
            },
        )
}

fn setup(c: &Case, twist: Vec6) -> (Servo<4>, ServoState<4>, [Point2; 4]) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let m = marks();
    let goal = goal();
    let scale = Vec6::new(0.08, 0.08, 0.15, 0.5, 0.5, 1.5);
    let truth = goal * se3::exp(&c.offset.component_mul(&scale));
    let mut image = project_marks(&k, &truth, &m).unwrap();
    for j in 0..4 {
        image[j] += c.pixel_noise[j];
    }
    let config = ServoConfig {
        mode: JacobianMode::ALL[c.mode],
        noise_px: if c.noise { 0.5 } else { 0.0 },
        ..Default::default()
    };
    let s_goal = project_marks(&k, &goal, &m).unwrap();
    let servo = Servo::new(config, m, k, Goal { image: s_goal, camera_T_gripper: goal }).unwrap();
    let mut state = ServoState::new(truth * se3::exp(&Vec6::new(0.002, -0.001, 0.003, 0.01, 0.0, -0.01)));
    state.iteration = c.iteration;
    state.initial = Some(truth);
    state.twist = twist;
    state.filtered = c.filtered;
    state.best_px = c.best_px;
    state.start_depth_m = 0.8;
    state.tau = c.tau;
    state.switched = c.switched;
    state.finish_steps = c.finish_steps;
    if c.iteration > 0 {
        state.path = Some(PosePath::new(&truth, &goal, &m));
    }
    (servo, state, image)
}

/// A twist within the default speed limits (fractions `a`, `b` of them).
fn within(v: [f64; 3], w: [f64; 3], a: f64, b: f64) -> Vec6 {
    let lim = TwistLimits::default();
    let unit = |x: [f64; 3]| {
        let x = nalgebra::Vector3::from(x);
        if x.norm() > 1e-9 { x / x.norm() } else { x }
    };
    let (v, w) = (unit(v) * (a * lim.linear_speed), unit(w) * (b * lim.angular_speed));
    Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_output_is_within_the_speed_limits_whatever_the_previous_twist(
        c in case(),
        raw in prop::array::uniform6(-1.0..1.0f64),
        exponent in -2i32..308,
    ) {
        let (servo, mut state, image) = setup(&c, Vec6::from(raw) * 10f64.powi(exponent));
        let mut tracker = ParaperspectiveTracker::default();
        let out = servo.step_checked(&mut state, &image, &mut tracker).unwrap();
        let t = out.twist.to_vector();
        prop_assert!(servo.config().limits.admits(&t), "{:?}: {t}", out.status);
        prop_assert_eq!(state.twist, t);
    }

    #[test]
    fn from_within_the_limits_every_output_is_within_the_acceleration_limits(
        c in case(),
        v in prop::array::uniform3(-1.0..1.0f64),
        w in prop::array::uniform3(-1.0..1.0f64),
        a in 0.0..1.0f64,
        b in 0.0..1.0f64,
    ) {
        let previous = within(v, w, a, b);
        let (servo, mut state, image) = setup(&c, previous);
        let mut tracker = ParaperspectiveTracker::default();
        let out = servo.step_checked(&mut state, &image, &mut tracker).unwrap();
        let t = out.twist.to_vector();
        let lim = servo.config().limits;
        let dt = servo.config().period_s;
        let d = t - previous;
        prop_assert!(lim.admits(&t));
        prop_assert!(d.fixed_rows::<3>(0).norm() <= lim.linear_accel * dt * (1.0 + 1e-9), "{:?}: {d}", out.status);
        prop_assert!(d.fixed_rows::<3>(3).norm() <= lim.angular_accel * dt * (1.0 + 1e-9), "{:?}: {d}", out.status);
    }
}

#[test]
fn non_finite_states_and_images_are_refused_and_change_nothing() {
    let c = Case {
        mode: 0,
        noise: false,
        offset: Vec6::repeat(0.1),
        pixel_noise: [Vector2::zeros(); 4],
        filtered: [Vector2::repeat(1.0); 4],
        iteration: 5,
        finish_steps: 0,
        tau: 1.0,
        switched: true,
        best_px: 3.0,
    };
    let mut tracker = ParaperspectiveTracker::default();
    for (field, bad) in
        [("twist", f64::NAN), ("twist", f64::INFINITY), ("filtered", f64::NAN), ("start_depth_m", f64::NAN)]
    {
        let (servo, mut state, image) = setup(&c, Vec6::zeros());
        match field {
            "twist" => state.twist[4] = bad,
            "filtered" => state.filtered[2].x = bad,
            _ => state.start_depth_m = bad,
        }
        let before = state;
        let err = servo.step_checked(&mut state, &image, &mut tracker).unwrap_err();
        assert_eq!(err, StepError::NonFiniteState { field });
        assert!(format!("{before:?}") == format!("{state:?}"), "{field}: the state changed");
    }
    let (servo, mut state, mut image) = setup(&c, Vec6::zeros());
    image[3].y = f64::NAN;
    assert_eq!(
        servo.step_checked(&mut state, &image, &mut tracker),
        Err(StepError::NonFiniteImage { mark: 3 })
    );
    // And 1e308, finite, is brought onto the limits.
    let (servo, mut state, image) = setup(&c, Vec6::new(1e308, -1e308, 0.0, 0.0, 1e308, 0.0));
    let out = servo.step_checked(&mut state, &image, &mut tracker).unwrap();
    assert!(servo.config().limits.admits(&out.twist.to_vector()), "{:?}", out.twist);
}

/// A servo is built only with valid intrinsics, parameters and marks: each bad one is named.
#[test]
fn a_servo_with_bad_intrinsics_parameters_or_marks_is_refused() {
    let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
    let m = marks();
    let pose = Pose::translation(0.0, 0.0, 0.6);
    let goal = Goal { image: project_marks(&k, &pose, &m).unwrap(), camera_T_gripper: pose };
    let ok = Servo::new(ServoConfig::default(), m, k, goal).unwrap();
    assert_eq!(ok.intrinsics(), &k);
    for bad in [Intrinsics { fx: -1.0, ..k }, Intrinsics { cy: f64::NAN, ..k }, Intrinsics { fy: 0.0, ..k }] {
        assert!(matches!(Servo::new(ServoConfig::default(), m, bad, goal), Err(ServoError::Intrinsics(_))));
    }
    let config = ServoConfig { period_s: -0.04, ..Default::default() };
    assert!(matches!(Servo::new(config, m, k, goal), Err(ServoError::Config { .. })));
    let mut m_bad = m;
    m_bad[2].y = f64::INFINITY;
    assert_eq!(
        Servo::new(ServoConfig::default(), m_bad, k, goal),
        Err(ServoError::NonFiniteMark { mark: 2 })
    );
    // The next phase keeps the marks and the intrinsics.
    let next = ok.with_goal(ServoConfig { noise_px: 0.3, ..Default::default() }, goal).unwrap();
    assert_eq!((next.intrinsics(), next.marks(), next.config().noise_px), (&k, &m, 0.3));
    assert_eq!(next.goal(), &goal);
}

/// The goal of a servo, at its construction and for the next phase, is checked: finite pixels inside the
/// image, a finite pose, the servo's number of marks, valid parameters; each bad one is named.
#[test]
fn a_goal_outside_the_image_non_finite_or_of_another_size_is_refused() {
    let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
    let m = marks();
    let pose = Pose::translation(0.0, 0.0, 0.6);
    let goal = Goal { image: project_marks(&k, &pose, &m).unwrap(), camera_T_gripper: pose };
    let ok = Servo::new(ServoConfig::default(), m, k, goal).unwrap();
    let config = ServoConfig::default();
    let mut nan = goal;
    nan.image[1].x = f64::NAN;
    assert_eq!(ok.with_goal(config, nan), Err(ServoError::NonFiniteGoal { mark: 1 }));
    assert_eq!(Servo::new(config, m, k, nan), Err(ServoError::NonFiniteGoal { mark: 1 }));
    // The image spans pixel centres 0..639 by 0..479, half a pixel beyond them at the borders.
    for (x, y, inside) in
        [(-0.5, 10.0, true), (-0.6, 10.0, false), (639.5, 479.5, true), (100.0, 479.6, false)]
    {
        let mut g = goal;
        g.image[3] = Point2::new(x, y);
        let got = ok.with_goal(config, g);
        if inside {
            assert!(got.is_ok(), "({x}, {y}): {got:?}");
        } else {
            assert!(
                matches!(got, Err(ServoError::GoalOutsideImage { mark: 3, width: 640, height: 480, .. })),
                "({x}, {y}): {got:?}"
            );
        }
    }
    let mut far = goal;
    far.camera_T_gripper.translation.vector.z = f64::INFINITY;
    assert_eq!(ok.with_goal(config, far), Err(ServoError::NonFiniteGoalPose));
    let bad = ServoConfig { damping: 0.0, ..config };
    assert_eq!(ok.with_goal(bad, goal), Err(ServoError::Config { field: "damping" }));
    // From a slice: the count is checked, then the rest as above.
    assert_eq!(
        ok.with_goal_pixels(config, &goal.image[..3], pose),
        Err(ServoError::GoalMarkCount { got: 3, need: 4 })
    );
    assert_eq!(ok.with_goal_pixels(config, &goal.image, pose), ok.with_goal(config, goal));
}
