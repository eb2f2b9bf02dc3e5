//! RViz markers of one step (`visualization_msgs/MarkerArray`): the
//! detected boxes coloured by the belief's share of each being the target,
//! the guess grid as a heat map, and the chosen action as text. Why every
//! step: an operator watching the robot must see what it believes before
//! it acts on it.

use nalgebra::Point3;
use search::episode::StepView;

use crate::msgs::{
    ColorRGBA, Header, Marker, MarkerArray, Point, Pose, Quaternion, Time, Vector3, marker,
};

/// Blue (0) to red (1) through green, the picture's heat-map colours.
pub fn heat(v: f32) -> ColorRGBA {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (r, g, b) = if v < 0.5 {
        (0.0, 2.0 * v, 1.0 - 2.0 * v)
    } else {
        (2.0 * v - 1.0, 2.0 - 2.0 * v, 0.0)
    };
    ColorRGBA { r, g, b, a: 0.8 }
}

fn base(ns: &str, id: i32, kind: i32, frame: &str, stamp: Time) -> Marker {
    Marker {
        header: Header {
            seq: 0,
            stamp,
            frame_id: frame.into(),
        },
        ns: ns.into(),
        id,
        kind,
        action: marker::ADD,
        pose: Pose {
            position: Point::default(),
            orientation: Quaternion::default(),
        },
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        ..Marker::default()
    }
}

/// The markers of one step, in `frame` (the map frame). The first marker
/// clears the previous step's (DELETEALL), so removed objects disappear.
pub fn from_step(view: &StepView, frame: &str, stamp: Time) -> MarkerArray {
    let mut markers = vec![Marker {
        action: marker::DELETEALL,
        ..base("gpomcp", 0, marker::CUBE, frame, stamp)
    }];
    markers.extend(object_markers(view, frame, stamp));
    markers.push(grid_marker(view, frame, stamp));
    markers.push(action_text(view, frame, stamp));
    MarkerArray { markers }
}

/// The belief's share of `object_i` being the target (0 when it has none).
fn share(view: &StepView, i: usize) -> f32 {
    let key = format!("object_{i}");
    view.log
        .belief
        .iter()
        .find(|(k, _)| *k == key)
        .map_or(0.0, |(_, s)| *s)
}

/// A world point as a message point.
fn point(p: &Point3<f32>) -> Point {
    Point {
        x: p.x as f64,
        y: p.y as f64,
        z: p.z as f64,
    }
}

/// Each object not removed: its box coloured by its share, then a label
/// with its name and share above it.
fn object_markers(view: &StepView, frame: &str, stamp: Time) -> Vec<Marker> {
    let mut markers = Vec::new();
    for (i, k) in view.known.objects.iter().enumerate() {
        if k.removed {
            continue;
        }
        let b = &k.obox;
        let mut m = base("objects", i as i32, marker::CUBE, frame, stamp);
        m.pose = crate::action::box_pose(b, frame, stamp).pose;
        m.scale = crate::action::box_size(b);
        m.color = heat(share(view, i));
        markers.push(m);
        let mut t = base("labels", i as i32, marker::TEXT_VIEW_FACING, frame, stamp);
        t.pose.position = Point {
            z: (b.center.z + b.half.z) as f64 + 0.08,
            ..point(&b.center)
        };
        t.scale.z = 0.06;
        t.color = ColorRGBA {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        };
        t.text = format!("object_{i} {:.2}", share(view, i));
        markers.push(t);
    }
    markers
}

/// The guess grid: one cube per usable cell, coloured by its probability
/// relative to the most likely cell.
fn grid_marker(view: &StepView, frame: &str, stamp: Time) -> Marker {
    let g = view.grid;
    let probs: Vec<f64> = (0..g.len()).map(|c| g.probability(c)).collect();
    let pmax = probs.iter().copied().fold(0.0f64, f64::max);
    let mut cells = base("guess_grid", 0, marker::CUBE_LIST, frame, stamp);
    let r = g.grid.resolution as f64;
    cells.scale = Vector3 {
        x: r,
        y: r,
        z: 0.005,
    };
    cells.color = ColorRGBA {
        r: 1.0,
        g: 1.0,
        b: 1.0,
        a: 0.8,
    };
    for (c, cell) in g.grid.cells.iter().enumerate() {
        if !g.usable.get(c).copied().unwrap_or(false) {
            continue;
        }
        cells.points.push(point(&cell.center));
        let v = if pmax > 0.0 { probs[c] / pmax } else { 0.0 };
        cells.colors.push(heat(v as f32));
    }
    cells
}

/// The step's action as text above the camera.
fn action_text(view: &StepView, frame: &str, stamp: Time) -> Marker {
    let mut text = base("action", 0, marker::TEXT_VIEW_FACING, frame, stamp);
    let cam = view.frame.believed_camera.translation.vector;
    text.pose.position = Point {
        x: cam.x as f64,
        y: cam.y as f64,
        z: cam.z as f64 + 0.4,
    };
    text.scale.z = 0.12;
    text.color = ColorRGBA {
        r: 1.0,
        g: 1.0,
        b: 0.2,
        a: 1.0,
    };
    text.text = format!("step {}: {}", view.log.step, view.log.action);
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heat_runs_blue_to_red() {
        assert_eq!((heat(0.0).b, heat(0.0).r), (1.0, 0.0));
        assert_eq!((heat(1.0).r, heat(1.0).b), (1.0, 0.0));
        assert_eq!(heat(0.5).g, 1.0);
        assert_eq!(heat(f32::NAN).b, 1.0);
    }
}
