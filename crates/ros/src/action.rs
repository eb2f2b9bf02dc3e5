//! What goes into and comes out of the actions, without the network: goal
//! poses of waypoints, joint trajectories of the torso and head presets,
//! boxes as remove goals, and the reverse mappings the simulated Fetch
//! needs (a goal pose back to a waypoint, joint positions back to a preset).

use nalgebra::{Point3, Vector3};
use world::{Head, OBox, RobotModel, Waypoint};

use crate::msgs::{
    FollowJointTrajectoryGoal, Header, JointTrajectory, JointTrajectoryPoint, Point, Pose,
    PoseStamped, Quaternion, RemoveObjectGoal, RosDuration, Time,
};

/// A quaternion of a rotation by `yaw` about z, in f64 (so that the yaw
/// comes back from it to f32 exactly).
pub fn yaw_quaternion(yaw: f32) -> Quaternion {
    let h = yaw as f64 / 2.0;
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: h.sin(),
        w: h.cos(),
    }
}

/// The yaw of a quaternion's x axis projected to the floor, `None` when
/// it is not finite or far from unit length.
pub fn quaternion_yaw(q: &Quaternion) -> Option<f64> {
    let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !n.is_finite() || (n - 1.0).abs() > 1e-3 {
        return None;
    }
    Some((2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z)))
}

/// `yaw` moved by whole turns to the branch nearest `reference`: TF's
/// quaternion gives yaw in (-pi, pi], while a scene may say 3.1416 (past
/// pi); the point-cloud pipeline must see the scene's number, bit for bit.
pub fn yaw_near(yaw: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    yaw + tau * ((reference - yaw) / tau).round()
}

pub fn header(frame: &str, stamp: Time) -> Header {
    Header {
        seq: 0,
        stamp,
        frame_id: frame.into(),
    }
}

/// The move_base goal of a waypoint, in the map frame.
pub fn waypoint_goal(w: &Waypoint, frame: &str, stamp: Time) -> PoseStamped {
    PoseStamped {
        header: header(frame, stamp),
        pose: Pose {
            position: Point {
                x: w.x as f64,
                y: w.y as f64,
                z: 0.0,
            },
            orientation: yaw_quaternion(w.yaw),
        },
    }
}

/// The waypoint a goal pose names: within 5 cm and 3 degrees, else `Err`
/// saying how far the nearest one is (the simulated base drives only
/// between the scene's waypoints).
pub fn waypoint_of(
    goal: &PoseStamped,
    model: &RobotModel,
    map_frame: &str,
) -> Result<usize, String> {
    let frame = goal.header.frame_id.trim_start_matches('/');
    if frame != map_frame {
        return Err(format!("goal in frame {frame:?}, expected {map_frame:?}"));
    }
    let p = goal.pose.position;
    if ![p.x, p.y, p.z].iter().all(|v| v.is_finite()) {
        return Err(format!(
            "goal position ({}, {}, {}) is not finite",
            p.x, p.y, p.z
        ));
    }
    let yaw = quaternion_yaw(&goal.pose.orientation).ok_or_else(|| {
        format!(
            "goal orientation {:?} is not a unit quaternion",
            goal.pose.orientation
        )
    })?;
    let best = model
        .waypoints
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let d = ((w.x as f64 - p.x).powi(2) + (w.y as f64 - p.y).powi(2)).sqrt();
            let dy = (yaw - w.yaw as f64 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            (i, d, dy.abs())
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match best {
        Some((i, d, dy)) if d <= 0.05 && dy <= 3f64.to_radians() => Ok(i),
        Some((i, d, dy)) => Err(format!(
            "no waypoint at ({:.3}, {:.3}, yaw {:.3}): the nearest, W{i}, is {d:.3} m and {:.1} deg away",
            p.x,
            p.y,
            yaw,
            dy.to_degrees()
        )),
        None => Err("the scene has no waypoints".into()),
    }
}

/// A one-point trajectory to these joint positions, reached in `secs`.
pub fn joint_goal(
    names: &[&str],
    positions: &[f64],
    secs: f64,
    stamp: Time,
) -> FollowJointTrajectoryGoal {
    FollowJointTrajectoryGoal {
        trajectory: JointTrajectory {
            header: header("", stamp),
            joint_names: names.iter().map(|s| s.to_string()).collect(),
            points: vec![JointTrajectoryPoint {
                positions: positions.to_vec(),
                velocities: vec![0.0; positions.len()],
                accelerations: Vec::new(),
                effort: Vec::new(),
                time_from_start: RosDuration::from_secs_f64(secs),
            }],
        },
        path_tolerance: Vec::new(),
        goal_tolerance: Vec::new(),
        goal_time_tolerance: RosDuration::from_secs_f64(0.5),
    }
}

/// The final positions of a trajectory goal's named joints, in `names` order.
pub fn final_positions(
    goal: &FollowJointTrajectoryGoal,
    names: &[&str],
) -> Result<Vec<f64>, String> {
    let t = &goal.trajectory;
    let last = t.points.last().ok_or("the trajectory has no points")?;
    if last.positions.len() != t.joint_names.len() {
        return Err(format!(
            "{} positions for {} joints",
            last.positions.len(),
            t.joint_names.len()
        ));
    }
    names
        .iter()
        .map(|n| {
            let i = t
                .joint_names
                .iter()
                .position(|j| j == n)
                .ok_or_else(|| format!("joint {n:?} missing from {:?}", t.joint_names))?;
            let v = last.positions[i];
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("joint {n:?} position {v} is not finite"))
            }
        })
        .collect()
}

/// The lift preset within `tol` of a torso position.
pub fn lift_of(model: &RobotModel, pos: f64, tol: f64) -> Result<usize, String> {
    model
        .lifts
        .iter()
        .position(|&l| (l as f64 - pos).abs() <= tol)
        .ok_or_else(|| {
            format!(
                "torso position {pos:.4} m is no lift preset of the scene ({:?})",
                model.lifts
            )
        })
}

/// The head preset within `tol` of pan and tilt.
pub fn head_of(model: &RobotModel, pan: f64, tilt: f64, tol: f64) -> Result<usize, String> {
    model
        .heads
        .iter()
        .position(|h: &Head| {
            (h.pan as f64 - pan).abs() <= tol && (h.tilt as f64 - tilt).abs() <= tol
        })
        .ok_or_else(|| format!("head pan {pan:.4}, tilt {tilt:.4} is no head preset of the scene"))
}

/// A box as a remove goal: its centre and yaw as a pose, its full size.
pub fn remove_goal(b: &OBox, frame: &str, stamp: Time) -> RemoveObjectGoal {
    RemoveObjectGoal {
        pose: box_pose(b, frame, stamp),
        size: box_size(b),
    }
}

/// A box's full size (twice its half extents): the remove goal's size and
/// the scale of a box marker.
pub fn box_size(b: &OBox) -> crate::msgs::Vector3 {
    crate::msgs::Vector3 {
        x: 2.0 * b.half.x as f64,
        y: 2.0 * b.half.y as f64,
        z: 2.0 * b.half.z as f64,
    }
}

/// A box's centre and yaw as a pose in `frame`.
pub fn box_pose(b: &OBox, frame: &str, stamp: Time) -> PoseStamped {
    PoseStamped {
        header: header(frame, stamp),
        pose: Pose {
            position: Point {
                x: b.center.x as f64,
                y: b.center.y as f64,
                z: b.center.z as f64,
            },
            orientation: yaw_quaternion(b.yaw),
        },
    }
}

/// The box of a remove goal (or a declared pose with a size), checked.
pub fn goal_box(
    pose: &PoseStamped,
    size: &crate::msgs::Vector3,
    map_frame: &str,
) -> Result<OBox, String> {
    let frame = pose.header.frame_id.trim_start_matches('/');
    if frame != map_frame {
        return Err(format!("box in frame {frame:?}, expected {map_frame:?}"));
    }
    let p = pose.pose.position;
    let s = [size.x, size.y, size.z];
    if ![p.x, p.y, p.z]
        .iter()
        .chain(&s)
        .all(|v| v.is_finite() && v.abs() < 1e4)
    {
        return Err(format!("box centre {p:?} or size {s:?} not finite"));
    }
    if s.iter().any(|v| *v <= 0.0) {
        return Err(format!("box size {s:?} must be positive"));
    }
    let yaw =
        quaternion_yaw(&pose.pose.orientation).ok_or("box orientation is not a unit quaternion")?;
    Ok(OBox::new(
        Point3::new(p.x as f32, p.y as f32, p.z as f32),
        yaw as f32,
        Vector3::new(s[0] as f32, s[1] as f32, s[2] as f32),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_comes_back_in_the_scene_branch() {
        // hidden_1's W2 faces 3.1416 rad, just past pi
        let w = world::Scene::builtin("hidden_1").unwrap().robot.waypoints[2].yaw;
        assert!(w as f64 > std::f64::consts::PI);
        let q = yaw_quaternion(w);
        let from_tf = quaternion_yaw(&q).unwrap();
        assert!(from_tf < 0.0, "TF gives the other branch: {from_tf}");
        assert_eq!(yaw_near(from_tf, w as f64) as f32, w);
        assert_eq!(yaw_near(0.5, 0.4), 0.5);
        assert!((yaw_near(-3.0, 9.0) - (-3.0 + 2.0 * std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn goals_map_back_to_presets_exactly() {
        let scene = world::Scene::builtin("hidden_1").unwrap();
        let m = &scene.robot;
        for (i, w) in m.waypoints.iter().enumerate() {
            let g = waypoint_goal(w, "map", Time::default());
            assert_eq!(waypoint_of(&g, m, "map"), Ok(i));
        }
        let mut g = waypoint_goal(&m.waypoints[0], "map", Time::default());
        g.pose.position.x += 0.3;
        assert!(
            waypoint_of(&g, m, "map")
                .unwrap_err()
                .contains("is 0.300 m")
        );
        g.header.frame_id = "odom".into();
        assert!(
            waypoint_of(&g, m, "map")
                .unwrap_err()
                .contains("frame \"odom\"")
        );
        for (k, l) in m.lifts.iter().enumerate() {
            let goal = joint_goal(&["torso_lift_joint"], &[*l as f64], 1.0, Time::default());
            let p = final_positions(&goal, &["torso_lift_joint"]).unwrap();
            assert_eq!(lift_of(m, p[0], 0.01), Ok(k));
        }
        let goal = joint_goal(&["a"], &[0.1], 1.0, Time::default());
        assert!(
            final_positions(&goal, &["b"])
                .unwrap_err()
                .contains("joint \"b\" missing")
        );
        let obj = &scene.objects[0].obox;
        let rg = remove_goal(obj, "map", Time::default());
        let back = goal_box(&rg.pose, &rg.size, "map").unwrap();
        assert_eq!(back.center, obj.center);
        assert_eq!(back.half, obj.half);
        assert!((back.yaw - obj.yaw).abs() < 1e-6);
    }
}
