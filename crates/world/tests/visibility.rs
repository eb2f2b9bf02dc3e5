use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use world::grid::*;
use world::visibility::{visible_cells_exact, visible_cells_reference, visible_cells_with};
use world::*;

fn look(from: Point3<f32>, dir: Vector3<f32>) -> View {
    let rot = UnitQuaternion::face_towards(&dir, &-Vector3::z());
    let pose = Isometry3::from_parts(Translation3::from(from.coords), rot);
    View::new(
        pose,
        &Intrinsics::from_hfov(320, 240, 60f32.to_radians(), 0.35, 4.5),
    )
}

fn cube(x: f32, y: f32, z: f32, s: f32) -> OBox {
    OBox::new(Point3::new(x, y, z), 0.0, Vector3::new(s, s, s))
}

#[test]
fn facing_face_only() {
    let v = look(Point3::new(0.0, 0.0, 1.0), Vector3::x());
    let t = cube(2.0, 0.0, 1.0, 0.2);
    let occ = Occluders::default();
    // Only the -x face faces the camera: the four ix = 0 cells.
    assert_eq!(
        visible_cells(&v, &t, &occ, &[], ALL, usize::MAX),
        0b0101_0101
    );
    // From above and to the +y side: -x, +y and +z faces.
    let v2 = look(Point3::new(0.0, 1.0, 2.0), Vector3::new(2.0, -1.0, -1.0));
    let m = visible_cells(&v2, &t, &occ, &[], ALL, usize::MAX);
    assert_eq!(m, 0b1111_1101, "all but cell 1 (+x, -y, bottom): {m:08b}");
}

#[test]
fn occlusion_by_furniture_and_objects() {
    let v = look(Point3::new(0.0, 0.0, 1.0), Vector3::x());
    let t = cube(2.0, 0.0, 1.0, 0.2);
    let wall = cube(1.0, 0.0, 1.0, 0.5);
    let occ = Occluders::new(&[wall]);
    assert_eq!(visible_cells(&v, &t, &occ, &[], ALL, usize::MAX), 0);
    // The same box as a movable object: blocks when active, not when removed.
    let others = [t, wall];
    let none = Occluders::default();
    assert_eq!(visible_cells(&v, &t, &none, &others, ALL, 0), 0);
    assert_eq!(visible_cells(&v, &t, &none, &others, 0b01, 0), 0b0101_0101);
    // A small blocker covering the lower half of the face hides the bottom cells only.
    let low = OBox::new(
        Point3::new(1.5, 0.0, 0.72),
        0.0,
        Vector3::new(0.05, 0.6, 0.55),
    );
    let m = visible_cells(&v, &t, &Occluders::new(&[low]), &[], ALL, usize::MAX);
    assert_eq!(m, 0b0101_0000, "{m:08b}");
}

#[test]
fn out_of_frustum_and_range() {
    let v = look(Point3::new(0.0, 0.0, 1.0), Vector3::x());
    let occ = Occluders::default();
    assert_eq!(
        visible_cells(&v, &cube(-2.0, 0.0, 1.0, 0.2), &occ, &[], ALL, usize::MAX),
        0,
        "behind"
    );
    assert_eq!(
        visible_cells(&v, &cube(6.0, 0.0, 1.0, 0.2), &occ, &[], ALL, usize::MAX),
        0,
        "too far"
    );
    assert_eq!(
        visible_cells(&v, &cube(2.0, 3.0, 1.0, 0.2), &occ, &[], ALL, usize::MAX),
        0,
        "left of the image"
    );
}

fn random_box(rng: &mut Pcg64, lo: f32, hi: f32) -> OBox {
    OBox::new(
        Point3::new(
            rng.random_range(0.5..3.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(0.2..1.4),
        ),
        rng.random_range(-3.2..3.2),
        Vector3::new(
            rng.random_range(lo..hi),
            rng.random_range(lo..hi),
            rng.random_range(lo..hi),
        ),
    )
}

#[test]
fn visible_cells_match_brute_force() {
    let mut rng = Pcg64::seed_from_u64(7);
    let mut exact_equal = 0;
    let mut dense_equal = 0;
    let n = 400;
    let mut total_seen = 0;
    for _ in 0..n {
        let cam = Point3::new(
            rng.random_range(-0.5..0.2),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.8..1.6),
        );
        let target_pt = Point3::new(
            rng.random_range(1.0..2.5),
            rng.random_range(-0.6..0.6),
            rng.random_range(0.3..1.2),
        );
        let v = look(cam, target_pt - cam);
        let statics: Vec<OBox> = (0..rng.random_range(0..12))
            .map(|_| random_box(&mut rng, 0.05, 0.6))
            .collect();
        let others: Vec<OBox> = (0..10).map(|_| random_box(&mut rng, 0.05, 0.3)).collect();
        let occ = Occluders::new(&statics);
        let active: u64 = rng.random::<u64>() & 0x3FF;
        let skip = rng.random_range(0..10usize);
        let t = others[skip];
        let fast = visible_cells(&v, &t, &occ, &others, active, skip);
        let exact = visible_cells_exact(&v, &t, &occ, &others, active, skip);
        let dense = visible_cells_reference(&v, &t, &occ, &others, active, skip, 15);
        // the same rule with the occlusion test passed in (as a depth image would answer it)
        let rays = RayBox::from_obox;
        let blockers: Vec<RayBox> = statics
            .iter()
            .chain(
                others
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != skip && active & (1 << i) != 0)
                    .map(|(_, b)| b),
            )
            .map(rays)
            .collect();
        let with = visible_cells_with(&v, &t, |w| {
            let d = [w[0] - v.origin[0], w[1] - v.origin[1], w[2] - v.origin[2]];
            !blockers.iter().any(|b| b.segment_blocked(&v.origin, &d))
        });
        assert_eq!(
            with, exact,
            "visible_cells_with with the ray test is the model"
        );
        assert_eq!(
            fast & !dense,
            0,
            "fast sees cells the dense reference does not"
        );
        exact_equal += (fast == exact) as usize;
        dense_equal += (fast == dense) as usize;
        total_seen += dense.count_ones();
    }
    assert_eq!(exact_equal, n, "culling must not change the answer");
    assert!(
        total_seen > 200,
        "the random cases must see something: {total_seen}"
    );
    assert!(
        dense_equal as f32 >= 0.85 * n as f32,
        "5 samples per patch agree with 225 in {dense_equal}/{n}"
    );
}

#[test]
fn builtin_views_match_brute_force() {
    for name in ["hidden_1", "hidden_3", "objects_10"] {
        let s = Scene::builtin(name).expect("builtin");
        let occ = Occluders::from_scene(&s);
        let boxes = s.object_boxes();
        for v in s.robot.all_views() {
            for i in 0..boxes.len() {
                let fast = visible_cells(&v, &boxes[i], &occ, &boxes, ALL, i);
                assert_eq!(
                    fast,
                    visible_cells_exact(&v, &boxes[i], &occ, &boxes, ALL, i),
                    "{name} object {i}"
                );
            }
        }
    }
}

#[test]
fn grid_queries_agree() {
    let s = Scene::builtin("objects_10").expect("builtin");
    let g = SurfaceGrid::new(&s, 0.02);
    assert!(g.len() > 3000, "{}", g.len());
    let occ = Occluders::from_scene(&s);
    let boxes = s.object_boxes();
    let mut out = Vec::new();
    let mut out2 = Vec::new();
    let mut seen_any = 0;
    for (k, v) in s.robot.all_views().iter().enumerate() {
        let active = if k % 2 == 0 { ALL } else { 0b10_1010_1010 };
        visible_grid_cells(v, &g, &occ, &boxes, active, &mut out);
        let brute: Vec<u32> = (0..g.len() as u32)
            .filter(|&i| grid_cell_visible(v, &g, i as usize, &occ, &boxes, active))
            .collect();
        assert_eq!(out, brute, "view {k}");
        let mask = static_grid_mask(v, &g, &occ);
        visible_grid_cells_masked(v, &g, &mask, &boxes, active, &mut out2);
        assert_eq!(out2, brute, "masked view {k}");
        let subset: Vec<u32> = (0..g.len() as u32).step_by(7).collect();
        visible_grid_subset_masked(v, &g, &mask, &subset, &boxes, active, &mut out2);
        let want: Vec<u32> = brute.iter().copied().filter(|i| i % 7 == 0).collect();
        assert_eq!(out2, want, "subset view {k}");
        seen_any += brute.len();
    }
    assert!(seen_any > 1000);
}

#[test]
fn cells_under_an_object_are_not_seen() {
    let s = Scene::builtin("objects_2").expect("builtin");
    let g = SurfaceGrid::new(&s, 0.02);
    let occ = Occluders::from_scene(&s);
    let boxes = s.object_boxes();
    let mut under = Vec::new();
    g.cells_under(&boxes[s.target], &mut under);
    assert!(under.len() >= 4, "{}", under.len());
    for v in s.robot.all_views() {
        for &c in &under {
            assert!(!grid_cell_visible(&v, &g, c as usize, &occ, &boxes, ALL));
        }
    }
    // With the object removed some view sees them.
    let any = s.robot.all_views().iter().any(|v| {
        under
            .iter()
            .any(|&c| grid_cell_visible(v, &g, c as usize, &occ, &boxes, !(1u64 << s.target)))
    });
    assert!(any);
}

#[test]
fn active_mask_sets_the_flagged_bits() {
    assert_eq!(world::active_mask([true, false, true]), 0b101);
    assert_eq!(world::active_mask(std::iter::repeat_n(true, 70)), u64::MAX);
    assert_eq!(world::active_mask([false; 3]), 0);
}
