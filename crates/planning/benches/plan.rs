//! Planning time per object: the built-in polyhedra and a 200-face prism (a 198-gon extruded), one core; with
//! default options (no arm, no camera) and with the simulator's scene (its gripper, arm and camera filters).
//! Measured in CPU time of the benchmarking thread (`CLOCK_THREAD_CPUTIME_ID`), so that other processes on a
//! loaded machine do not inflate the figures; criterion's "time" lines are CPU time.

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use planning::{Gripper, PlanOptions, plan_grasps};
use std::hint::black_box;

#[path = "../examples/common/scene.rs"]
mod scene;

/// A prism over a regular `sides`-gon of circumradius `r` (metres), `sides + 2` faces.
fn polygon_prism(sides: usize, r: f64, depth: f64) -> Polyhedron {
    let profile: Vec<[f64; 2]> = (0..sides)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / sides as f64;
            [r * t.cos(), r * (1.0 + t.sin())]
        })
        .collect();
    Polyhedron::prism(&profile, depth).unwrap()
}

/// The `sides`-gon prism of [`Polyhedron::prism`] with every face split into triangles (fans), as an OBJ export
/// would give it: `4 sides − 4` triangles.
fn triangulated(p: &Polyhedron) -> Polyhedron {
    let faces: Vec<Vec<usize>> =
        p.faces().iter().flat_map(|f| (1..f.len() - 1).map(move |k| vec![f[0], f[k], f[k + 1]])).collect();
    Polyhedron::new(p.vertices().to_vec(), faces).unwrap()
}

/// CPU time of the calling thread, nanoseconds.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec and CLOCK_THREAD_CPUTIME_ID is supported on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Criterion measurement: the benchmarking thread's CPU time.
struct CpuTime;

/// Formats nanoseconds of CPU time.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns cpu")
        } else if ns < 1e6 {
            (1e-3, "µs cpu")
        } else if ns < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, throughput: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match *throughput {
            Throughput::Elements(e) | Throughput::ElementsAndBytes { elements: e, .. } => e as f64,
            Throughput::Bytes(b) | Throughput::BytesDecimal(b) => b as f64,
            Throughput::Bits(b) => b as f64,
        };
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v);
        "per cpu-second"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns() - start
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

fn bench(c: &mut Criterion<CpuTime>) {
    let gripper = Gripper::default();
    let options = PlanOptions::default();
    let mut objects: Vec<(String, Polyhedron)> =
        BUILTIN_NAMES.iter().map(|n| (n.to_string(), Polyhedron::builtin(n).unwrap())).collect();
    objects.push(("prism-200-faces".into(), polygon_prism(198, 0.03, 0.05)));
    objects.push(("triangulated-prism".into(), triangulated(&polygon_prism(50, 0.03, 0.05))));
    for (name, object) in &objects {
        let plan = plan_grasps(object, &gripper, &options).unwrap();
        assert!(!plan.grasps.is_empty(), "{name}: no grasp");
        c.bench_function(&format!("plan/{name} ({} faces)", object.faces().len()), |b| {
            b.iter(|| plan_grasps(black_box(object), &gripper, &options).unwrap())
        });
        // With the simulator's scene: its gripper, the arm (inverse kinematics) and camera filters.
        let (scene_gripper, scene) = scene::scene_options(object);
        assert!(!plan_grasps(object, &scene_gripper, &scene).unwrap().grasps.is_empty(), "{name}: no grasp");
        c.bench_function(&format!("plan-scene/{name} ({} faces)", object.faces().len()), |b| {
            b.iter(|| plan_grasps(black_box(object), &scene_gripper, &scene).unwrap())
        });
    }
    // The ε evaluation alone (64 wrenches in 6-D) on the box's best grasp.
    let object = Polyhedron::builtin("box").unwrap();
    let g = plan_grasps(&object, &gripper, &options).unwrap().grasps.remove(0);
    let com = object.centre_of_mass();
    let lambda = object.max_distance_from(&com);
    c.bench_function("epsilon/two 4-vertex patches, 8-edge pyramids", |b| {
        b.iter(|| planning::quality::epsilon(black_box(&g.contacts), 0.5, 8, &com, lambda))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(CpuTime);
    targets = bench
}
criterion_main!(benches);
