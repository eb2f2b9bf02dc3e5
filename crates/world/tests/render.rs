use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use world::*;

const ROOM: &str = r#"
[room]
size = [4.0, 4.0]
height = 2.5

[[furniture]]
name = "t"
kind = "table"
pose = [2.0, 3.0, 0.0]
size = [1.0, 0.6, 0.7]

[[objects]]
name = "c"
class = "cup"
size = [0.2, 0.2, 0.2]
on = "t"
target = true

[robot]
# The second waypoint sees the cup's far side, as the fairness rule needs.
waypoints = [[1.0, 1.0, 0.0], [3.3, 3.0, 3.14]]

[target]
class = "cup"
size = [0.2, 0.2, 0.2]
"#;

fn scene() -> Scene {
    Scene::from_toml_str(ROOM, "room.toml").expect("valid")
}

fn intr() -> Intrinsics {
    Intrinsics::from_hfov(160, 120, 60f32.to_radians(), 0.35, 4.5)
}

#[test]
fn depth_of_a_wall_is_analytic() {
    let s = scene();
    // At (1, 1, 1.2) looking along +x at the wall x = 4 (3 m away), below the table's view.
    let pose = look_at(&Point3::new(1.0, 1.0, 1.2), &Point3::new(4.0, 1.0, 1.2));
    let f = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &NoiseModel::default(),
        &mut Pcg64::seed_from_u64(1),
    );
    let w = 160;
    // Depth along the optical axis is the same (3 m) for every pixel on a fronto-parallel wall.
    for (u, v) in [(80, 60), (5, 5), (120, 100), (40, 90)] {
        let z = f.depth[v * w + u];
        assert!((z - 3.0).abs() < 1e-3, "pixel ({u}, {v}) depth {z}");
    }
    // Walls are lit and not the background.
    assert_ne!(f.color[60 * w + 80], [128, 128, 128]);
}

#[test]
fn depth_of_a_box_face_and_removal() {
    let s = scene();
    let cup = s.target_object().obox;
    // Looking at the cup's -y face from 1.5 m in front of it, at its centre height.
    let eye = Point3::new(cup.center.x, cup.center.y - 1.5, cup.center.z);
    let pose = look_at(&eye, &cup.center);
    let mut rng = Pcg64::seed_from_u64(1);
    let f = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &NoiseModel::default(),
        &mut rng,
    );
    let z = f.depth[60 * 160 + 80];
    assert!((z - (1.5 - 0.1)).abs() < 1e-3, "{z}");
    // Removed: the ray goes on to the table's far edge region or the wall behind.
    let g = render(
        &s,
        &[false],
        &pose,
        &intr(),
        &NoiseModel::default(),
        &mut rng,
    );
    assert!(g.depth[60 * 160 + 80] > 1.5 || g.depth[60 * 160 + 80] == 0.0);
    // The cup is textured: its face is not one flat colour.
    let mut colours: Vec<[u8; 3]> = (70..90)
        .flat_map(|u| (50..70).map(move |v| (u, v)))
        .map(|(u, v)| f.color[v * 160 + u])
        .collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 3, "{}", colours.len());
}

#[test]
fn back_projection_round_trip() {
    let s = scene();
    let pose = s
        .robot
        .camera_pose(
            &Config {
                waypoint: 0,
                lift: 1,
                head: 4,
            },
            &PoseError::ZERO,
        )
        .expect("cfg");
    let f = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &NoiseModel::default(),
        &mut Pcg64::seed_from_u64(1),
    );
    let cloud = frame_to_cloud(&f);
    assert!(cloud.len() > 160 * 120 / 2);
    // Every back-projected point lies on some rendered surface: inside the room's shell
    // and either on the floor, a wall, the table or the cup (within 2 mm).
    let boxes: Vec<OBox> = s
        .furniture_boxes()
        .into_iter()
        .chain(s.object_boxes())
        .collect();
    for p in cloud.iter().step_by(37) {
        let on_room = p.z.abs() < 2e-3
            || (p.x - 0.0).abs() < 2e-3
            || (p.x - 4.0).abs() < 2e-3
            || (p.y - 0.0).abs() < 2e-3
            || (p.y - 4.0).abs() < 2e-3
            || (p.z - 2.5).abs() < 2e-3;
        let on_box = boxes.iter().any(|b| {
            let l = b.to_local(p);
            let d = (l.x.abs() - b.half.x)
                .max(l.y.abs() - b.half.y)
                .max(l.z.abs() - b.half.z);
            d.abs() < 2e-3
        });
        assert!(on_room || on_box, "{p:?}");
    }
}

#[test]
fn pose_error_frame_reports_the_believed_pose() {
    let s = scene();
    let believed = look_at(&Point3::new(1.0, 1.0, 1.2), &Point3::new(4.0, 1.0, 1.2));
    let err = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, -0.1),
        UnitQuaternion::identity(),
    );
    let mut rng = Pcg64::seed_from_u64(3);
    let f = render_with_pose_error(
        &s,
        &[true],
        &believed,
        &err,
        &intr(),
        &NoiseModel::default(),
        &mut rng,
    );
    assert_eq!(f.camera_pose, believed);
    // The true camera is 0.1 m further back along its optical axis: the wall reads 3.1 m.
    assert!(
        (f.depth[60 * 160 + 80] - 3.1).abs() < 1e-3,
        "{}",
        f.depth[60 * 160 + 80]
    );
}

#[test]
fn noise_is_seeded_and_scaled() {
    let s = scene();
    let pose = look_at(&Point3::new(1.0, 1.0, 1.2), &Point3::new(4.0, 1.0, 1.2));
    let n = NoiseModel {
        depth_k: 0.01,
        color_sigma: 5.0,
    };
    let a = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &n,
        &mut Pcg64::seed_from_u64(5),
    );
    let b = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &n,
        &mut Pcg64::seed_from_u64(5),
    );
    assert_eq!(a.depth, b.depth);
    let clean = render(
        &s,
        &[true],
        &pose,
        &intr(),
        &NoiseModel::default(),
        &mut Pcg64::seed_from_u64(5),
    );
    // Normalised error (noisy - clean) / (k z^2) must be standard normal.
    let e: Vec<f32> = a
        .depth
        .iter()
        .zip(&clean.depth)
        .filter(|(_, c)| **c > 0.0)
        .map(|(n, c)| (n - c) / (0.01 * c * c))
        .collect();
    let mean = e.iter().sum::<f32>() / e.len() as f32;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / e.len() as f32).sqrt();
    assert!(
        mean.abs() < 0.05 && (sd - 1.0).abs() < 0.05,
        "mean {mean} sd {sd}"
    );
}

#[test]
fn reference_images_and_prior_cloud() {
    let s = scene();
    let refs = render_target_reference(&s, 4, 96, 96);
    assert_eq!(refs.len(), 4);
    for f in &refs {
        let hits = f.depth.iter().filter(|&&z| z > 0.0).count();
        assert!(hits > 300 && hits < 96 * 96, "{hits}");
    }
    let cloud = prior_map_cloud(&s, 0.05);
    assert!(cloud.len() > 1000);
    assert!(
        cloud
            .iter()
            .all(|p| p.x >= -1e-4 && p.x <= 4.0001 && p.z >= -1e-4 && p.z <= 2.5001)
    );
    let _ = Vector3::<f32>::zeros();
}
